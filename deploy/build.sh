#!/usr/bin/env bash
# Installs the Debian packages (deploy/setup.sh), configures and builds armada into build/.
# Extra arguments go to cmake's configure step (e.g. -DARMADA_WERROR=ON).
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/setup.sh
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
cmake --build build -j "$(nproc)"
