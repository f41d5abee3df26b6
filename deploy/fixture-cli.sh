# What deploy's fixture scripts (ssh-hosts.sh, slurm-local.sh) share, sourced by each: their exit
# codes, --help from the script's header comment, one-line errors, and the `up|down DIR` head of
# their command lines. A script sets fixture_name and fixture_help (the sed range of its header
# comment) first, then calls `fixture_command "$@"`: cmd and dir are set, the rest of its
# arguments are left in fixture_args for its own options.
EXIT_FAIL=1
EXIT_USAGE=2
EXIT_UNSUPPORTED=77

usage() { sed -n "$fixture_help" "${BASH_SOURCE[-1]}" | sed 's/^# \{0,1\}//'; }  # the script's own header
die() { echo "$fixture_name: $2" >&2; exit "$1"; }

fixture_command() {
  [ $# -ge 1 ] || { usage >&2; exit $EXIT_USAGE; }
  cmd=$1; shift
  case "$cmd" in
    -h|--help|help) usage; exit 0 ;;
    up|down) ;;
    *) die $EXIT_USAGE "unknown command '$cmd' (expected up or down; --help)" ;;
  esac
  [ $# -ge 1 ] || die $EXIT_USAGE "$cmd needs a directory (--help)"
  dir=$1; shift
  fixture_args=("$@")
}
