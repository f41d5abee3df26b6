#!/usr/bin/env bash
# Generates an optional DDS Security setup for armada (Cyclone DDS 0.10 built-in plugins:
# PKI-DH authentication, permissions access control, AES-GCM-GMAC cryptography) into OUT_DIR:
# two CAs, one identity per process (plant, coordinator, agent-<id>), a signed governance
# document, one signed permissions document per process and one Cyclone XML fragment per
# process. Run `bash deploy/security-init.sh --help` for usage. Needs bash and openssl only.
set -euo pipefail

prog="security-init.sh"

usage() {
  cat <<'EOF'
Usage: bash deploy/security-init.sh OUT_DIR --agents ID[,ID...] [options]

Generates DDS Security material for one armada deployment into OUT_DIR (created; its parent
is created too if needed):
  ca/identity_ca.{key,pem}         identity CA (signs the process identities)
  ca/permissions_ca.{key,pem}      permissions CA (signs governance and permissions)
  identities/<process>.{key,pem}   one key + certificate per process
  governance.{xml,p7s}             domain rules, signed
  permissions/<process>.{xml,p7s}  what each process may publish / subscribe, signed
  <process>.xml                    Cyclone DDS config fragment (Domain/Security) per process
where <process> is plant, coordinator and agent-<id> for every --agents id.

Options:
  --agents 1,2,3,4        arm ids of the agents (required; decimal integers >= 1, no repeats)
  --domain-id-range A-B   DDS domain ids the governance and permissions cover (default 0-230;
                          a single id such as 7 is accepted)
  --days N                validity of the certificates and permissions, from now (default 365)
  --force                 replace OUT_DIR if it exists and was made by this script
  -h, --help              show this help

Run a process secured by giving it the loopback profile and its fragment, e.g.
  CYCLONEDDS_URI=file:///abs/deploy/cyclonedds-loopback.xml,file:///abs/OUT_DIR/agent-1.xml
Each process needs its own fragment: one shared CYCLONEDDS_URI gives every process the same
identity and permissions. The CA keys in OUT_DIR/ca are needed only to sign; keep them away
from the processes.

Exit status: 0 written, 2 bad arguments or environment (nothing written), 1 openssl failed
(nothing written: OUT_DIR is replaced only once everything is generated).
EOF
}

die() {
  echo "$prog: error: $*" >&2
  exit 2
}

# ------------------------------------------------------------------------------------------
# Arguments

out_dir=""
agents_arg=""
range_arg="0-230"
days=365
force=0

need_value() {  # option, number of remaining args
  [ "$2" -ge 2 ] || die "$1 needs a value (see --help)"
}

while [ $# -gt 0 ]; do
  case "$1" in
    -h | --help) usage; exit 0 ;;
    --agents) need_value "$1" $#; agents_arg="$2"; shift 2 ;;
    --agents=*) agents_arg="${1#*=}"; shift ;;
    --domain-id-range) need_value "$1" $#; range_arg="$2"; shift 2 ;;
    --domain-id-range=*) range_arg="${1#*=}"; shift ;;
    --days) need_value "$1" $#; days="$2"; shift 2 ;;
    --days=*) days="${1#*=}"; shift ;;
    --force) force=1; shift ;;
    --) shift; [ $# -eq 1 ] && [ -z "$out_dir" ] || die "expected exactly one OUT_DIR"; out_dir="$1"; shift ;;
    -*) die "unknown option '$1' (see --help)" ;;
    *) [ -z "$out_dir" ] || die "more than one OUT_DIR given ('$out_dir' and '$1')"; out_dir="$1"; shift ;;
  esac
done

[ -n "$out_dir" ] || die "missing OUT_DIR (see --help)"
[ -n "$agents_arg" ] || die "missing --agents (e.g. --agents 1,2,3,4)"

is_uint() { [[ "$1" =~ ^[0-9]+$ ]] && [ "${#1}" -le 9 ]; }

agents=()
IFS=',' read -r -a agent_items <<<"$agents_arg"
[[ "$agents_arg" != *, && "$agents_arg" != ,* && "$agents_arg" != *,,* ]] \
  || die "--agents '$agents_arg': empty item in the list"
for a in "${agent_items[@]}"; do
  is_uint "$a" || die "--agents: '$a' is not a decimal agent id"
  a=$((10#$a))  # 01 -> 1: topic names use the plain decimal id (armada_command_1)
  [ "$a" -ge 1 ] || die "--agents: agent ids start at 1 (got 0)"
  for b in "${agents[@]+"${agents[@]}"}"; do
    [ "$a" -ne "$b" ] || die "--agents: agent id $a given twice"
  done
  agents+=("$a")
done

if [[ "$range_arg" =~ ^([0-9]+)-([0-9]+)$ ]]; then
  dmin=${BASH_REMATCH[1]}; dmax=${BASH_REMATCH[2]}
elif [[ "$range_arg" =~ ^[0-9]+$ ]]; then
  dmin=$range_arg; dmax=$range_arg
else
  die "--domain-id-range '$range_arg': expected MIN-MAX (e.g. 0-230) or one id"
fi
is_uint "$dmin" && is_uint "$dmax" || die "--domain-id-range '$range_arg': ids out of range"
dmin=$((10#$dmin)); dmax=$((10#$dmax))
[ "$dmax" -le 230 ] || die "--domain-id-range '$range_arg': DDS domain ids stop at 230"
[ "$dmin" -le "$dmax" ] || die "--domain-id-range '$range_arg': MIN is greater than MAX"

is_uint "$days" && [ "$((10#$days))" -ge 1 ] && [ "$((10#$days))" -le 36500 ] \
  || die "--days '$days': expected a whole number of days, 1..36500"
days=$((10#$days))

command -v openssl >/dev/null 2>&1 \
  || die "openssl not found on PATH (Debian: apt-get install openssl)"

# Absolute OUT_DIR. Its path goes into file: URIs inside XML and into the comma-separated
# CYCLONEDDS_URI, so commas, whitespace and XML metacharacters would break it: refuse them.
path_ok() { [[ "$1" =~ ^(/[A-Za-z0-9._+-]+)+$ ]]; }
path_msg="use only letters, digits and . _ + - in the path (no commas, spaces or quotes: they break file: URIs and CYCLONEDDS_URI)"
case "$out_dir" in /*) abs_out="$out_dir" ;; *) abs_out="$PWD/$out_dir" ;; esac
while [[ "$abs_out" == */ && "$abs_out" != / ]]; do abs_out="${abs_out%/}"; done
base="${abs_out##*/}"
[ -n "$base" ] && [ "$base" != "." ] && [ "$base" != ".." ] \
  || die "OUT_DIR '$out_dir': name a directory to create, not '.', '..' or '/'"
path_ok "$abs_out" || die "OUT_DIR '$abs_out': $path_msg"
# Resolve '..' and symlinks in the parent (created if missing), so the URIs are canonical.
parent="${abs_out%/*}"; parent="${parent:-/}"
mkdir -p -- "$parent" 2>/dev/null || die "cannot create the parent directory '$parent'"
parent="$(cd -- "$parent" && pwd -P)" || die "cannot enter '$parent'"
abs_out="${parent%/}/$base"
path_ok "$abs_out" || die "OUT_DIR '$abs_out' (after resolving symlinks): $path_msg"

marker=".armada-security-init"
if [ -e "$abs_out" ] || [ -L "$abs_out" ]; then
  [ "$force" -eq 1 ] || die "OUT_DIR '$abs_out' exists (use --force to replace it)"
  [ -d "$abs_out" ] && [ ! -L "$abs_out" ] || die "OUT_DIR '$abs_out' exists and is not a directory"
  [ -f "$abs_out/$marker" ] \
    || die "OUT_DIR '$abs_out' exists but was not made by $prog; refusing to replace it even with --force"
fi

# ------------------------------------------------------------------------------------------
# Generation, into a temporary sibling directory that replaces OUT_DIR only once complete.

work="$(mktemp -d "${parent%/}/.$base.tmp.XXXXXX")" || die "cannot write in '$parent'"
cleanup() { [ -z "${work:-}" ] || rm -rf -- "$work"; }
trap cleanup EXIT

umask 077  # private keys and the CA serial files: owner only
mkdir -p "$work/ca" "$work/identities" "$work/permissions"

ossl_log="$work/openssl.log"
ossl() {  # openssl with its chatter in a log; the log is printed on failure
  if ! openssl "$@" >>"$ossl_log" 2>&1; then
    echo "$prog: error: openssl $1 failed:" >&2
    sed 's/^/  /' "$ossl_log" >&2
    exit 1
  fi
}

# Keys: ECDSA P-256 ("EC-prime256v1" in the DDS Security spec; RSA-2048 is the other choice
# the built-in authentication plugin accepts). Faster to generate and to sign with during the
# authentication handshake, which every pair of participants runs at discovery.
new_key() { ossl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$1"; }

# Subject names: O=armada plus a CN; no value may contain a comma (Cyclone matches the
# permissions subject_name as a comma-separated key=value list).
org="armada"

new_ca() {  # name, CN
  new_key "$work/ca/$1.key"
  ossl req -x509 -new -sha256 -key "$work/ca/$1.key" -days "$days" \
    -subj "/O=$org/CN=$2" -out "$work/ca/$1.pem"
}
new_ca identity_ca "armada identity CA"
new_ca permissions_ca "armada permissions CA"

processes=(plant coordinator)
for a in "${agents[@]}"; do processes+=("agent-$a"); done

declare -A subject_of
for p in "${processes[@]}"; do
  new_key "$work/identities/$p.key"
  ossl req -new -sha256 -key "$work/identities/$p.key" -subj "/O=$org/CN=$p" \
    -out "$work/identities/$p.csr"
  ossl x509 -req -sha256 -in "$work/identities/$p.csr" -days "$days" \
    -CA "$work/ca/identity_ca.pem" -CAkey "$work/ca/identity_ca.key" \
    -CAserial "$work/ca/identity_ca.srl" -CAcreateserial -out "$work/identities/$p.pem"
  rm -f "$work/identities/$p.csr"
  # The permissions subject_name is the certificate subject in RFC 2253 form (most specific
  # first, e.g. CN=agent-1,O=armada), read back from the certificate so the two always agree.
  subject_of[$p]="$(openssl x509 -noout -subject -nameopt RFC2253 -in "$work/identities/$p.pem")"
  subject_of[$p]="${subject_of[$p]#subject=}"
done

sign() {  # xml -> p7s, S/MIME clear-signed by the permissions CA (signer cert included)
  ossl smime -sign -text -in "$1" -out "${1%.xml}.p7s" \
    -signer "$work/ca/permissions_ca.pem" -inkey "$work/ca/permissions_ca.key"
}

# Validity of the permissions grants: UTC, with an explicit Z.
not_before="$(date -u +%Y-%m-%dT%H:%M:%SZ)"
not_after="$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%SZ)"

# Governance. Choices:
# - allow_unauthenticated_participants=false, enable_join_access_control=true: only processes
#   with an identity from our CA and a permissions document naming them join the domain.
# - rtps_protection_kind NONE: protecting whole RTPS messages would add a second MAC on top of
#   the per-submessage protection below for every packet, for nothing armada needs.
# - discovery and liveliness SIGN: what topics exist and who is alive is not secret (the topic
#   names are in this script), but forged endpoint announcements or liveliness messages could
#   make a process match a fake peer or declare a live agent dead; a MAC stops that.
# - metadata SIGN: every submessage (DATA, HEARTBEAT, ACKNACK, GAP) carries a MAC, so nobody
#   outside a topic can inject, replay or suppress samples (a forged GAP or HEARTBEAT can make
#   a reliable reader skip data). SIGN_WITH_ORIGIN_AUTHENTICATION would also stop a reader of
#   a topic (e.g. agent 3 reading armada_ee_1) from forging samples as its writer, at one
#   extra MAC per receiver; armada's processes are trusted once authenticated, so plain SIGN.
# - data ENCRYPT: the payload (torques, joint states, positions) is AES-GCM encrypted; on
#   samples of ~100 bytes it costs about the same as SIGN (GMAC) and keeps the plant's state
#   and the control inputs private to the processes allowed to read them.
gov="$work/governance.xml"
cat >"$gov" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- armada DDS Security governance, generated by deploy/$prog. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range><min>$dmin</min><max>$dmax</max></id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>SIGN</discovery_protection_kind>
      <liveliness_protection_kind>SIGN</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>SIGN</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign "$gov"

# Permissions: one grant per process, default DENY. Topic expressions are fnmatch patterns.
# The per-step, watch and formation topics are in the default partition: a rule without a
# <partitions> element covers exactly that. armada_status is written in a partition per process
# (armada-plant, armada-agent-3, ...) and read by most processes with the wildcard "*"
# (runtime/shared/topics.hpp): each process may write its status in its own partition only (an agent's
# credentials cannot speak as the plant there) and read it in any.
topics_xml() {  # topic names/patterns -> <topics> block
  echo "          <topics>"
  for t in "$@"; do echo "            <topic>$t</topic>"; done
  echo "          </topics>"
}
status_xml() {  # publish or subscribe, partition -> a rule for armada_status in that partition
  echo "        <$1>"
  echo "          <topics><topic>armada_status</topic></topics>"
  echo "          <partitions><partition>$2</partition></partitions>"
  echo "        </$1>"
}
status_partition_of() {  # process -> the partition its status is written in (runtime/src/shared/topics.cpp)
  echo "armada-$1"  # armada-plant, armada-coordinator, armada-agent-3
}

write_permissions() {  # process; publish topics...; "--"; subscribe topics...
  local p="$1"; shift
  local pub=() sub=()
  while [ "$1" != "--" ]; do pub+=("$1"); shift; done
  shift
  sub=("$@")
  local f="$work/permissions/$p.xml"
  cat >"$f" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- armada DDS Security permissions of '$p', generated by deploy/$prog. -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="armada_$p">
      <subject_name>${subject_of[$p]}</subject_name>
      <validity>
        <not_before>$not_before</not_before>
        <not_after>$not_after</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id_range><min>$dmin</min><max>$dmax</max></id_range>
        </domains>
        <publish>
$(topics_xml "${pub[@]}")
        </publish>
$(status_xml publish "$(status_partition_of "$p")")
        <subscribe>
$(topics_xml "${sub[@]}")
        </subscribe>
$(status_xml subscribe '*')
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  sign "$f"
}

write_permissions plant \
  'armada_state_*' -- \
  'armada_command_*' armada_formation
write_permissions coordinator \
  armada_formation -- \
  'armada_watch_*'
for a in "${agents[@]}"; do
  # Any agent may read any ee topic: formation revisions change the neighbour sets.
  write_permissions "agent-$a" \
    "armada_command_$a" "armada_ee_$a" "armada_watch_$a" -- \
    "armada_state_$a" 'armada_ee_*' armada_formation
done

# Cyclone DDS fragments. The plugin libraries are named without a path: Debian's libddsc
# finds them in /usr/lib/<triplet>/libddsc0debian/.
for p in "${processes[@]}"; do
  cat >"$work/$p.xml" <<EOF
<!-- Cyclone DDS Security for armada process '$p', generated by deploy/$prog.
     Use after the loopback profile:
     CYCLONEDDS_URI=file:///abs/deploy/cyclonedds-loopback.xml,file://$abs_out/$p.xml -->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain id="any">
    <Security>
      <Authentication>
        <Library path="dds_security_auth" initFunction="init_authentication" finalizeFunction="finalize_authentication"/>
        <IdentityCA>file:$abs_out/ca/identity_ca.pem</IdentityCA>
        <IdentityCertificate>file:$abs_out/identities/$p.pem</IdentityCertificate>
        <PrivateKey>file:$abs_out/identities/$p.key</PrivateKey>
      </Authentication>
      <AccessControl>
        <Library path="dds_security_ac" initFunction="init_access_control" finalizeFunction="finalize_access_control"/>
        <PermissionsCA>file:$abs_out/ca/permissions_ca.pem</PermissionsCA>
        <Governance>file:$abs_out/governance.p7s</Governance>
        <Permissions>file:$abs_out/permissions/$p.p7s</Permissions>
      </AccessControl>
      <Cryptographic>
        <Library path="dds_security_crypto" initFunction="init_crypto" finalizeFunction="finalize_crypto"/>
      </Cryptographic>
    </Security>
  </Domain>
</CycloneDDS>
EOF
done

# Everything but the keys and CA serials may be world-readable.
chmod 755 "$work" "$work/ca" "$work/identities" "$work/permissions"
chmod 644 "$work"/*.xml "$work"/governance.p7s "$work"/ca/*.pem "$work"/identities/*.pem \
  "$work"/permissions/*
rm -f "$ossl_log"
printf 'made by deploy/%s on %s for: %s\n' "$prog" "$not_before" "${processes[*]}" >"$work/$marker"
chmod 644 "$work/$marker"

if [ -e "$abs_out" ]; then rm -rf -- "$abs_out"; fi
mv -- "$work" "$abs_out"
work=""

# ------------------------------------------------------------------------------------------
# Summary

profile="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)/cyclonedds-loopback.xml"
echo "$prog: wrote $abs_out"
echo "  ca/identity_ca.{key,pem} ca/permissions_ca.{key,pem}   (the .key files sign; keep them off the run hosts)"
echo "  identities/<process>.{key,pem}   subjects O=$org,CN=<process>, valid $days days"
echo "  governance.{xml,p7s}             domains $dmin-$dmax; join+read+write access control; data ENCRYPT, metadata/discovery/liveliness SIGN"
echo "  permissions/<process>.{xml,p7s}  valid $not_before .. $not_after, default DENY"
echo "  <process>.xml                    Cyclone Domain/Security fragment"
echo "Run each process with its own CYCLONEDDS_URI:"
for p in "${processes[@]}"; do
  printf '  %-12s CYCLONEDDS_URI=file://%s,file://%s/%s.xml\n' "$p" "$profile" "$abs_out" "$p"
done
