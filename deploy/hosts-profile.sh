#!/usr/bin/env bash
# Writes the Cyclone DDS (0.10) profile for running armada across several hosts without
# multicast: unicast discovery to a fixed list of hosts, one network interface, automatic
# participant indices sized for the number of armada processes per host.
# See docs/multi-host.md. Exit codes: 0 ok, 2 bad input, 1 could not write --out.
set -euo pipefail

usage() {
  cat <<'EOF'
Usage: hosts-profile.sh --interface IFACE_OR_ADDRESS --peers HOST[,HOST...]
                        --processes-per-host N [--out FILE]

Writes a Cyclone DDS profile for a multi-host armada deployment to stdout (or FILE): no
multicast, unicast discovery to every listed host, DDS traffic on one interface only, and
ParticipantIndex auto with room for N armada processes on each host.

  --interface IFACE_OR_ADDRESS  the interface DDS uses: a name (eth0, enp3s0) or this host's
                                IPv4 address on it. A name lets every host use the same file;
                                an address must be one of --peers.
  --peers HOST,...              every host that runs armada processes, this one included:
                                IPv4 addresses or host names, comma-separated
  --processes-per-host N        the most armada processes (plant, coordinator, agent processes;
                                an agent process with --id 1,3 counts once) on any one host
  --out FILE                    write FILE (atomically) instead of stdout
  -h, --help                    this text

Use it with: CYCLONEDDS_URI=file:///etc/armada/cyclonedds.xml
Example: hosts-profile.sh --interface eth0 --peers 10.0.0.1,10.0.0.2,10.0.0.3 --processes-per-host 3
EOF
}

die() { echo "hosts-profile: $*" >&2; exit 2; }

is_ipv4() {
  local IFS=. a
  [[ "$1" =~ ^[0-9]{1,3}\.[0-9]{1,3}\.[0-9]{1,3}\.[0-9]{1,3}$ ]] || return 1
  for a in $1; do [ "$((10#$a))" -le 255 ] || return 1; done
}
# RFC 1123 host name; an all-numeric dotted name must be a valid IPv4 address instead.
is_hostname() {
  [[ "$1" =~ ^[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$ ]] &&
    [ "${#1}" -le 253 ] && ! [[ "$1" =~ ^[0-9.]+$ ]]
}
is_ifname() { [[ "$1" =~ ^[A-Za-z0-9][A-Za-z0-9_.@-]{0,14}$ ]] && ! [[ "$1" =~ ^[0-9.]+$ ]]; }

interface="" peers_arg="" have_peers=0 processes="" out=""
while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage; exit 0 ;;
    --interface|--peers|--processes-per-host|--out)
      [ $# -ge 2 ] || die "$1 needs a value (--help)"
      opt=$1 val=$2; shift 2 ;;
    --interface=*|--peers=*|--processes-per-host=*|--out=*)
      opt=${1%%=*} val=${1#*=}; shift ;;
    *) die "unknown argument '$1' (--help)" ;;
  esac
  case "$opt" in
    --interface) interface=$val ;;
    --peers) peers_arg=$val; have_peers=1 ;;
    --processes-per-host) processes=$val ;;
    --out) out=$val ;;
  esac
done

[ -n "$interface" ] || die "--interface is required (an interface name or this host's IPv4 address; --help)"
if is_ipv4 "$interface"; then
  interface_attr="address=\"$interface\""
elif is_ifname "$interface"; then
  interface_attr="name=\"$interface\""
else
  die "bad --interface '$interface': neither an IPv4 address nor an interface name"
fi

[ "$have_peers" -eq 1 ] && [ -n "${peers_arg//[ ,]/}" ] || die "--peers is required: every host's address, comma-separated"
peers=()
IFS=, read -r -a items <<<"$peers_arg"
for p in "${items[@]}"; do
  p=${p// /}
  [ -n "$p" ] || die "empty entry in --peers '$peers_arg'"
  if [[ "$p" == *:* ]]; then die "bad peer address '$p': IPv6 and :PORT are not supported (give an IPv4 address or host name)"; fi
  is_ipv4 "$p" || is_hostname "$p" || die "bad peer address '$p' (expected an IPv4 address such as 10.0.0.1 or a host name)"
  for q in "${peers[@]+"${peers[@]}"}"; do [ "$q" != "$p" ] || die "peer '$p' is listed twice"; done
  peers+=("$p")
done
if is_ipv4 "$interface"; then
  found=0
  for q in "${peers[@]}"; do [ "$q" != "$interface" ] || found=1; done
  [ "$found" -eq 1 ] || die "--interface address $interface is not in --peers: processes on this host would not discover each other"
fi

[ -n "$processes" ] || die "--processes-per-host is required (the most armada processes on one host)"
[[ "$processes" =~ ^[0-9]+$ ]] || die "bad --processes-per-host '$processes' (a whole number >= 1)"
processes=$((10#$processes))
[ "$processes" -ge 1 ] || die "--processes-per-host must be at least 1"
# Unicast ports are 7400 + 250 d + 10 + 2 i (and +11); i must stay below 120 or domain d's
# ports run into domain d+1's.
[ "$processes" -le 117 ] || die "--processes-per-host $processes is too many (at most 117: participant index i <= 119)"
max_index=$((processes + 2))

peer_lines=""
for p in "${peers[@]}"; do peer_lines+="        <Peer address=\"$p\"/>"$'\n'; done

# (No double dash may appear inside an XML comment, hence the option names without theirs.)
profile() {
  cat <<EOF
<!-- armada multi-host Cyclone DDS profile (Cyclone DDS 0.10), written by deploy/hosts-profile.sh with
       interface $interface, peers $(IFS=,; echo "${peers[*]}"), processes-per-host $processes
     The same file serves every host when the interface is given by name.
     - No multicast: participants find each other by unicast discovery (SPDP) sent to every Peer,
       at the ports of participant indices 0..MaxAutoParticipantIndex-1 on each.
     - ParticipantIndex auto: each process takes the lowest free index i on its host (one index per
       process, however many participants it has), which fixes its unicast ports:
       7400 + 250 d + 10 + 2 i (discovery) and 7400 + 250 d + 11 + 2 i (data), d the domain id.
     - MaxAutoParticipantIndex = processes per host + 2 = $max_index. Cyclone DDS 0.10.2 is off by
       one here: it hands out indices 0..Max-1 only (its search loop steps past the index it bound
       before testing the bound, so index Max ends in "Failed to find a free participant index"),
       i.e. Max processes per host, not the Max+1 the name suggests. The 2 spare indices let a
       second copy of an agent get in and be refused by name (armada's duplicate check runs over
       DDS) and a diagnostic such as ddsperf join a full host. -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <Internal>
      <!-- A deleted writer waits at most this for acknowledgements (Cyclone: 1 s), as in
           armada's loopback profile: a reader killed with -9 never acknowledges. -->
      <WriterLingerDuration>200 ms</WriterLingerDuration>
    </Internal>
    <General>
      <Interfaces>
        <NetworkInterface $interface_attr/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>$max_index</MaxAutoParticipantIndex>
      <Peers>
${peer_lines%$'\n'}
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
EOF
}

if [ -z "$out" ]; then
  profile
else
  dir=$(dirname -- "$out")
  [ -d "$dir" ] || { echo "hosts-profile: cannot write '$out': directory '$dir' does not exist" >&2; exit 1; }
  tmp=$(mktemp "$dir/.hosts-profile.XXXXXX") || { echo "hosts-profile: cannot write in '$dir'" >&2; exit 1; }
  if profile >"$tmp" && chmod 644 "$tmp" && mv -f "$tmp" "$out"; then
    echo "hosts-profile: wrote $out" >&2
  else
    rm -f "$tmp"; echo "hosts-profile: cannot write '$out'" >&2; exit 1
  fi
fi
