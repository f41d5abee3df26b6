#!/usr/bin/env bash
# Installs every Debian package armada needs to build, test and run. Idempotent: apt-get skips
# what is already there. Run as root (CI) or with sudo.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  cyclonedds-dev cyclonedds-tools
  libeigen3-dev
  libprotobuf-dev protobuf-compiler
  libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libcli11-dev zlib1g-dev nlohmann-json3-dev libcpp-httplib-dev
  procps iproute2 openssl curl
  openssh-client openssh-server     # armada run --hosts (ssh, tar over it); its tests' sshd per namespace
  python3
  universal-ctags                   # deploy/long-functions.py: where each function starts and ends (a test holds the limit)
  python3-matplotlib python3-numpy  # armada report's figures (/usr/bin/python3)
  chromium                          # the live view's browser test
  rt-tests                          # cyclictest: the benchmark's scheduling anchor (deploy/bench.py)
  slurm-wlm munge                   # armada sweep --slurm; its test's single-node Slurm (deploy/slurm-local.sh)
  parallel rsync                    # armada sweep --hosts (GNU parallel over ssh, rsync for its transfers)
)

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

# Node.js runs the independent checks in tests/js (an MCAP reader, the browser test); a machine
# that has it from elsewhere keeps its own.
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then missing+=(nodejs npm); fi

if [ "${#missing[@]}" -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages already installed"
else
  echo "setup: installing ${missing[*]}"
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The test tools' npm packages, exactly as tests/js/package-lock.json pins them.
js_dir="$(dirname "$0")/../tests/js"
if [ ! -f "$js_dir/node_modules/.package-lock.json" ] || [ "$js_dir/package-lock.json" -nt "$js_dir/node_modules/.package-lock.json" ]; then
  echo "setup: npm ci in tests/js"
  (cd "$js_dir" && npm ci --no-audit --no-fund --loglevel=error)
fi
