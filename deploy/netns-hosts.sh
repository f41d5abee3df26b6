#!/usr/bin/env bash
# Emulates several hosts on one machine with Linux network namespaces, to rehearse a multi-host
# armada deployment (docs/multi-host.md). Nothing is added to the root namespace's networking:
#
#   PREFIX-h0 (eth0 A.B.C.1/24) ─┐
#   PREFIX-h1 (eth0 A.B.C.2/24) ─┼─ veth h0, h1, ... ── bridge br0 in namespace PREFIX-br
#   ...                          ─┘
#
# Each veth pair is created from inside PREFIX-br with its peer end moved straight into the host
# namespace, so the root namespace never holds an interface, even briefly. The subnet is not
# routed anywhere: a host namespace can reach only the other host namespaces.
#
# Exit codes: 0 ok; 1 failure; 2 bad usage; 77 namespaces cannot be made here (not root, no
# `ip netns`, no bridge or veth support in the kernel) -- a test can treat 77 as "skip".
set -uo pipefail

readonly EXIT_FAIL=1 EXIT_USAGE=2 EXIT_UNSUPPORTED=77

usage() {
  cat <<'EOF'
Usage: netns-hosts.sh up     [--hosts N] [--prefix P] [--subnet A.B.C.0/24]
       netns-hosts.sh down   [--prefix P]
       netns-hosts.sh exec   [--prefix P] HOST CMD [ARG...]
       netns-hosts.sh status [--prefix P]
       netns-hosts.sh peers  [--prefix P]

Network namespaces P-h0 .. P-h(N-1) act as hosts on one private /24, joined by a bridge that
lives in its own namespace P-br. Host i has eth0 = A.B.C.(i+1)/24 and lo up.

  up      create N hosts (default 3, at most 253); fails if P's namespaces already exist
  down    end the processes left in them (SIGTERM, SIGKILL after 3 s), then delete every
          namespace named P-h<number> or P-br, and with them their veths and the bridge;
          succeeds when there is nothing to delete
  exec    run CMD in a host's namespace; HOST is h0, 0, or the full name P-h0
  status  one line per host: namespace, address, interface
  peers   the host addresses as a comma-separated list (for hosts-profile.sh --peers)

Options (also from the environment: ARMADA_NETNS_PREFIX, ARMADA_NETNS_SUBNET, ARMADA_NETNS_HOSTS):
  --prefix P            namespace name prefix (default armada)
  --subnet A.B.C.0/24   private /24 for the hosts (default 10.203.0.0/24)
  --hosts N             number of hosts for `up` (default 3)

Must run as root. Exit 77 when namespaces, veth pairs or bridges cannot be made here.
EOF
}

die() { echo "netns-hosts: $2" >&2; exit "$1"; }

prefix=${ARMADA_NETNS_PREFIX:-armada}
subnet=${ARMADA_NETNS_SUBNET:-10.203.0.0/24}
hosts=${ARMADA_NETNS_HOSTS:-3}

[ $# -ge 1 ] || { usage >&2; exit $EXIT_USAGE; }
cmd=$1; shift
case "$cmd" in
  -h|--help|help) usage; exit 0 ;;
  up|down|exec|status|peers) ;;
  *) die $EXIT_USAGE "unknown command '$cmd' (expected up, down, exec, status or peers; --help)" ;;
esac

while [ $# -gt 0 ]; do
  case "$1" in
    -h|--help) usage; exit 0 ;;
    --prefix) [ $# -ge 2 ] || die $EXIT_USAGE "--prefix needs a value"; prefix=$2; shift 2 ;;
    --prefix=*) prefix=${1#*=}; shift ;;
    --subnet) [ $# -ge 2 ] || die $EXIT_USAGE "--subnet needs a value"; subnet=$2; shift 2 ;;
    --subnet=*) subnet=${1#*=}; shift ;;
    --hosts) [ $# -ge 2 ] || die $EXIT_USAGE "--hosts needs a value"; hosts=$2; shift 2 ;;
    --hosts=*) hosts=${1#*=}; shift ;;
    --) shift; break ;;
    -*) [ "$cmd" = exec ] && break; die $EXIT_USAGE "unknown option '$1' (--help)" ;;
    *) break ;;
  esac
done
[ "$cmd" = exec ] || [ $# -eq 0 ] || die $EXIT_USAGE "unexpected argument '$1' (--help)"

[[ "$prefix" =~ ^[A-Za-z][A-Za-z0-9_-]{0,31}$ ]] ||
  die $EXIT_USAGE "bad --prefix '$prefix' (a letter, then up to 31 letters, digits, '_' or '-')"

# A.B.C.0/24 -> net=A.B.C
if [[ "$subnet" =~ ^([0-9]{1,3})\.([0-9]{1,3})\.([0-9]{1,3})\.0/24$ ]] &&
   [ "${BASH_REMATCH[1]}" -le 255 ] && [ "${BASH_REMATCH[2]}" -le 255 ] && [ "${BASH_REMATCH[3]}" -le 255 ]; then
  net="$((10#${BASH_REMATCH[1]})).$((10#${BASH_REMATCH[2]})).$((10#${BASH_REMATCH[3]}))"
else
  die $EXIT_USAGE "bad --subnet '$subnet' (expected A.B.C.0/24, e.g. 10.203.0.0/24)"
fi

bridge_ns="$prefix-br"

# Namespaces this script owns under the prefix, host ones sorted by number.
host_namespaces() {
  ip netns list 2>/dev/null | awk '{print $1}' | grep -E "^${prefix}-h[0-9]+$" |
    awk -v n=$((${#prefix} + 3)) '{ print substr($0, n), $0 }' | sort -n | cut -d' ' -f2
}
owned_namespaces() {
  host_namespaces
  ip netns list 2>/dev/null | awk '{print $1}' | grep -Fx "$bridge_ns"
}

need_ip() {
  command -v ip >/dev/null 2>&1 || die $EXIT_UNSUPPORTED "cannot make network namespaces: 'ip' (iproute2) is not installed"
  ip netns list >/dev/null 2>&1 || die $EXIT_UNSUPPORTED "cannot make network namespaces: this 'ip' has no working 'ip netns'"
}
need_root() {
  [ "$EUID" -eq 0 ] || die $EXIT_UNSUPPORTED "cannot make network namespaces: must run as root (uid $EUID)"
}

# Creates a throw-away namespace and a bridge and a veth pair inside it: exits 77 with the
# kernel's own complaint when any of them is not possible here.
probe() {
  need_ip
  need_root
  local p="$prefix-probe$$" err
  if ! err=$(ip netns add "$p" 2>&1); then
    die $EXIT_UNSUPPORTED "cannot make network namespaces: ip netns add: ${err//$'\n'/ }"
  fi
  if ! err=$(ip -n "$p" link add probebr type bridge 2>&1); then
    ip netns del "$p" 2>/dev/null
    die $EXIT_UNSUPPORTED "cannot make a bridge in a network namespace: ${err//$'\n'/ }"
  fi
  if ! err=$(ip -n "$p" link add probev0 type veth peer name probev1 2>&1); then
    ip netns del "$p" 2>/dev/null
    die $EXIT_UNSUPPORTED "cannot make a veth pair in a network namespace: ${err//$'\n'/ }"
  fi
  ip netns del "$p" 2>/dev/null || true
}

# Ends the processes still running in our namespaces (a namespace lives on, with its veths, as
# long as a process is in it): SIGTERM, then SIGKILL after 3 s.
stop_processes() {
  local ns pids="" deadline=$((SECONDS + 3))
  for ns in $(owned_namespaces); do pids+=" $(ip netns pids "$ns" 2>/dev/null | tr '\n' ' ')"; done
  [ -n "${pids// /}" ] || return 0
  # shellcheck disable=SC2086
  kill -TERM $pids 2>/dev/null
  while [ $SECONDS -lt $deadline ]; do
    pids=$(for p in $pids; do kill -0 "$p" 2>/dev/null && echo "$p"; done)
    [ -n "$pids" ] || return 0
    sleep 0.1
  done
  # shellcheck disable=SC2086
  kill -KILL $pids 2>/dev/null || true
}

delete_all() {
  local ns rc=0
  stop_processes
  for ns in $(owned_namespaces); do
    ip netns del "$ns" 2>/dev/null || { echo "netns-hosts: could not delete namespace $ns" >&2; rc=$EXIT_FAIL; }
  done
  return $rc
}

# The address a host namespace really has (whatever --subnet it was made with).
host_address() { ip -n "$1" -4 -o addr show dev eth0 2>/dev/null | awk '{ sub(/\/.*/, "", $4); print $4; exit }'; }

cmd_up() {
  [[ "$hosts" =~ ^[0-9]+$ ]] && [ "$((10#$hosts))" -ge 1 ] && [ "$((10#$hosts))" -le 253 ] ||
    die $EXIT_USAGE "bad --hosts '$hosts' (1 to 253)"
  hosts=$((10#$hosts))
  probe
  if [ -n "$(owned_namespaces)" ]; then
    die $EXIT_FAIL "namespaces of prefix '$prefix' already exist ($(owned_namespaces | tr '\n' ' ')); run '$0 down --prefix $prefix' first"
  fi
  # Any failure from here on removes what was made.
  fail() { echo "netns-hosts: up failed: $1" >&2; delete_all; exit $EXIT_FAIL; }
  local err i ns
  err=$(ip netns add "$bridge_ns" 2>&1) || fail "ip netns add $bridge_ns: $err"
  err=$( { ip -n "$bridge_ns" link set lo up &&
           ip -n "$bridge_ns" link add br0 type bridge stp_state 0 forward_delay 0 &&
           ip -n "$bridge_ns" link set br0 up; } 2>&1) || fail "bridge in $bridge_ns: $err"
  # The bridge's namespace has no iptables rules, but keep bridged frames out of netfilter anyway.
  ip netns exec "$bridge_ns" sh -c 'for f in /proc/sys/net/bridge/bridge-nf-call-*; do [ -w "$f" ] && echo 0 > "$f"; done' 2>/dev/null || true
  for ((i = 0; i < hosts; i++)); do
    ns="$prefix-h$i"
    err=$( { ip netns add "$ns" &&
             ip -n "$bridge_ns" link add "h$i" type veth peer name eth0 netns "$ns" &&
             ip -n "$bridge_ns" link set "h$i" master br0 &&
             ip -n "$bridge_ns" link set "h$i" up &&
             ip -n "$ns" link set lo up &&
             ip -n "$ns" addr add "$net.$((i + 1))/24" dev eth0 &&
             ip -n "$ns" link set eth0 up; } 2>&1) || fail "host $ns: $err"
  done
  # veth carrier comes up asynchronously; wait (up to 5 s) until every host's eth0 is UP.
  local deadline=$((SECONDS + 5)) down_hosts
  while :; do
    down_hosts=""
    for ((i = 0; i < hosts; i++)); do
      ip -n "$prefix-h$i" -br link show eth0 2>/dev/null | grep -q ' UP ' || down_hosts+=" $prefix-h$i"
    done
    [ -z "$down_hosts" ] && break
    [ $SECONDS -lt $deadline ] || fail "eth0 did not come up in:$down_hosts"
    sleep 0.1
  done
  cmd_status
}

cmd_down() {
  need_ip
  [ -n "$(owned_namespaces)" ] || exit 0
  need_root
  delete_all || exit $EXIT_FAIL
  [ -z "$(owned_namespaces)" ] || die $EXIT_FAIL "namespaces left: $(owned_namespaces | tr '\n' ' ')"
}

cmd_status() {
  local ns
  for ns in $(host_namespaces); do
    echo "$ns $(host_address "$ns") eth0"
  done
}

cmd_peers() {
  local ns out=""
  for ns in $(host_namespaces); do out+="${out:+,}$(host_address "$ns")"; done
  [ -n "$out" ] || die $EXIT_FAIL "no hosts of prefix '$prefix' (run '$0 up' first)"
  echo "$out"
}

cmd_exec() {
  [ $# -ge 2 ] || die $EXIT_USAGE "usage: exec [--prefix P] HOST CMD [ARG...]"
  local host=$1 ns; shift
  case "$host" in
    "$prefix"-h[0-9]*) ns=$host ;;
    h[0-9]*) ns="$prefix-$host" ;;
    [0-9]*) ns="$prefix-h$host" ;;
    *) die $EXIT_USAGE "bad HOST '$host' (h0, 0 or $prefix-h0)" ;;
  esac
  need_ip
  need_root
  host_namespaces | grep -Fxq "$ns" || die $EXIT_FAIL "no such host namespace '$ns' (run '$0 up' first; '$0 status' lists them)"
  exec ip netns exec "$ns" "$@"
}

case "$cmd" in
  up) cmd_up ;;
  down) cmd_down ;;
  status) need_ip; need_root; cmd_status ;;
  peers) need_ip; need_root; cmd_peers ;;
  exec) cmd_exec "$@" ;;
esac
