#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs what the tests need (Debian and Python
# packages), checks the crate layering, then runs every Rust test (unit, integration, golden
# record-and-compare, Python-reader checks) in the one release profile.
set -euo pipefail
cd "$(dirname "$0")/.."

# System packages: python3 + pip for the independent readers (mcap, onnxruntime); lavapipe
# (software Vulkan) and llvmpipe GL for the headless renderer; Xvfb + ImageMagick for the
# real-window smoke test.
need_apt=()
command -v python3 >/dev/null || need_apt+=(python3 python3-pip)
for pkg in mesa-vulkan-drivers libvulkan1 libegl1 libgl1-mesa-dri xvfb xauth imagemagick \
  libxkbcommon-x11-0 libxcursor1 libxrandr2 libxi6 libx11-xcb1 fonts-dejavu-core; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
if [ ${#need_apt[@]} -gt 0 ]; then
  apt-get update
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${need_apt[@]}"
fi

# Python packages used by tests as independent checkers.
python3 -m pip install --quiet --disable-pip-version-check -r scripts/requirements-test.txt

bash scripts/check-deps.sh
# Style: rustfmt defaults (ARCHITECTURE.md); skipped where the toolchain has no rustfmt.
if cargo fmt --version >/dev/null 2>&1; then
  cargo fmt --all --check
fi

# Mesa wants a private runtime dir and a writable shader cache.
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d /tmp/mpcrl-xdg.XXXXXX)}"
chmod 0700 "$XDG_RUNTIME_DIR"
export XDG_CACHE_HOME="${XDG_CACHE_HOME:-$(mktemp -d /tmp/mpcrl-cache.XXXXXX)}"

# Tests that need the Python checkers fail (instead of skipping) when this is set.
export MPCRL_REQUIRE_PYTHON_CHECKS=1
cargo test --release --workspace --locked
