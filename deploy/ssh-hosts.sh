#!/usr/bin/env bash
# Hosts you can ssh into, on one machine: the network namespaces of deploy/netns-hosts.sh, each
# running a real OpenSSH server on its own address with a host key and an authorized key made
# here. For rehearsing `armada run --hosts` (docs/multi-host.md), for its tests and for the
# benchmark's multi-host rows. Nothing listens outside the namespaces' own subnet, which is
# routed nowhere.
#
#   ssh-hosts.sh up DIR [--hosts N] [--prefix P] [--subnet A.B.C.0/24]
#   ssh-hosts.sh down DIR [--prefix P]
#
# `up` writes into DIR (made if missing):
#   key, key.pub          the client's key (authorized on every host)
#   hostkey, hostkey.pub  the hosts' key (one for all, listed in known_hosts per address)
#   known_hosts           every host's address with the host key: StrictHostKeyChecking stays on
#   ssh_config            Host h0 … h(N-1) with HostName, User root, IdentityFile, known_hosts,
#                         BatchMode: `ssh -F DIR/ssh_config h1` reaches host 1
#   sshd_config, sshd-<i>.pid, sshd-<i>.log
#   hosts                 one line per host: name address namespace
# and prints the hosts. Run the client inside one of the namespaces (the root namespace has no
# route into their subnet): `deploy/netns-hosts.sh exec --prefix P h0 ssh -F DIR/ssh_config h1`.
# Exit 77 (skip) when namespaces cannot be made or sshd is not installed, 2 on bad arguments,
# 1 when a server did not come up (everything made is removed again).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
fixture_name=ssh-hosts
fixture_help='2,23p'
# shellcheck source=deploy/fixture-cli.sh
source "$here/fixture-cli.sh"
fixture_command "$@"
set -- "${fixture_args[@]}"
netns_args=()
hosts=3
while [ $# -gt 0 ]; do
  case "$1" in
    --hosts) [ $# -ge 2 ] || die $EXIT_USAGE "--hosts needs a value"; hosts=$2; shift 2 ;;
    --prefix|--subnet) [ $# -ge 2 ] || die $EXIT_USAGE "$1 needs a value"; netns_args+=("$1" "$2"); shift 2 ;;
    *) die $EXIT_USAGE "unknown option '$1' (--help)" ;;
  esac
done
mkdir -p "$dir"
dir="$(cd "$dir" && pwd -P)"

stop_servers() {
  local f
  for f in "$dir"/sshd-*.pid; do
    [ -e "$f" ] || continue
    kill -TERM "$(cat "$f")" 2>/dev/null || true
    rm -f "$f"
  done
}

if [ "$cmd" = down ]; then
  stop_servers
  exec bash "$here/netns-hosts.sh" down "${netns_args[@]}"
fi

[ -x /usr/sbin/sshd ] || die $EXIT_UNSUPPORTED "no OpenSSH server here (/usr/sbin/sshd; Debian package openssh-server)"
command -v ssh >/dev/null && command -v ssh-keygen >/dev/null ||
  die $EXIT_UNSUPPORTED "no OpenSSH client here (ssh, ssh-keygen; Debian package openssh-client)"
rc=0
out=$(bash "$here/netns-hosts.sh" up --hosts "$hosts" "${netns_args[@]}" 2>&1) || rc=$?
[ "$rc" -eq 0 ] || { echo "$out" >&2; exit "$rc"; }
fail() {
  echo "ssh-hosts: up failed: $1" >&2
  stop_servers
  bash "$here/netns-hosts.sh" down "${netns_args[@]}" >/dev/null 2>&1 || true
  exit $EXIT_FAIL
}

rm -f "$dir/key" "$dir/key.pub" "$dir/hostkey" "$dir/hostkey.pub"
ssh-keygen -q -t ed25519 -N '' -C armada-test-client -f "$dir/key" || fail "ssh-keygen (client key)"
ssh-keygen -q -t ed25519 -N '' -C armada-test-host -f "$dir/hostkey" || fail "ssh-keygen (host key)"
cp "$dir/key.pub" "$dir/authorized_keys"
chmod 600 "$dir/key" "$dir/hostkey" "$dir/authorized_keys"
cat >"$dir/sshd_config" <<EOF
# Written by deploy/ssh-hosts.sh: one configuration for every namespaced host; the address
# comes on the command line (-o ListenAddress).
HostKey $dir/hostkey
AuthorizedKeysFile $dir/authorized_keys
PermitRootLogin prohibit-password
PasswordAuthentication no
KbdInteractiveAuthentication no
# The test's directory is not owned the way StrictModes wants.
StrictModes no
UsePAM no
PrintMotd no
AcceptEnv none
# Lets a launcher see a dead peer within seconds as well (ClientAlive* is the server's side).
ClientAliveInterval 2
ClientAliveCountMax 3
EOF
mkdir -p /run/sshd
chmod 755 /run/sshd

: >"$dir/known_hosts"
: >"$dir/hosts"
{
  echo "# Written by deploy/ssh-hosts.sh: the namespaced hosts."
  echo "Host h*"
  echo "  User root"
  echo "  IdentityFile $dir/key"
  echo "  IdentitiesOnly yes"
  echo "  UserKnownHostsFile $dir/known_hosts"
  echo "  StrictHostKeyChecking yes"
  echo "  BatchMode yes"
  echo "  ConnectTimeout 5"
  echo "  LogLevel ERROR"
} >"$dir/ssh_config"
i=0
while read -r ns address _; do
  name="h$i"
  echo "$address $(cut -d' ' -f1,2 "$dir/hostkey.pub")" >>"$dir/known_hosts"
  printf 'Host %s\n  HostName %s\n' "$name" "$address" >>"$dir/ssh_config"
  echo "$name $address $ns" >>"$dir/hosts"
  ip netns exec "$ns" /usr/sbin/sshd -f "$dir/sshd_config" -o "ListenAddress=$address" \
    -o "PidFile=$dir/sshd-$i.pid" -E "$dir/sshd-$i.log" || fail "sshd in $ns: $(tail -n 3 "$dir/sshd-$i.log" 2>/dev/null)"
  i=$((i + 1))
done < <(bash "$here/netns-hosts.sh" status "${netns_args[@]}")
[ "$i" -gt 0 ] || fail "no host namespaces"

# Ready when every server answers a login from the first host (within 10 s).
first_ns=$(awk 'NR == 1 { print $3 }' "$dir/hosts")
deadline=$((SECONDS + 10))
while read -r name address _; do
  until ip netns exec "$first_ns" ssh -F "$dir/ssh_config" "$name" true 2>"$dir/probe.log"; do
    [ $SECONDS -lt $deadline ] || fail "sshd on $name ($address) does not answer: $(tr '\n' ' ' <"$dir/probe.log")"
    sleep 0.1
  done
done <"$dir/hosts"
rm -f "$dir/probe.log"
cat "$dir/hosts"
