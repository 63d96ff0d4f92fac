#!/usr/bin/env bash
# Layering check (run by CI): the dependency directions of ARCHITECTURE.md.
#  - sim, mpc, recordings depend on no workspace crate; learn only on sim and mpc;
#  - no GUI or rerun crate (egui, eframe, wgpu, winit, rerun, re_*) below app;
#  - rapier directly only in sim, clarabel directly only in mpc.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
say() { printf 'check-deps: %s\n' "$*" >&2; }
# `cargo tree --offline` below needs the locked packages' index entries and sources on this
# machine: fetch them first (a no-op where they are; on a fresh machine the offline tree
# failed without it).
cargo fetch --locked --quiet || say "cargo fetch failed; trying the offline tree anyway"

direct() { # direct normal dependencies of a package, one name per line
  cargo tree -p "$1" -e normal --depth 1 --prefix none --offline 2>/dev/null \
    | tail -n +2 | awk '{print $1}' | sort -u
}
all() { # every normal dependency, transitively
  cargo tree -p "$1" -e normal --prefix none --offline 2>/dev/null | awk '{print $1}' | sort -u
}

declare -A allowed_ws=(
  [mpcrl-sim]=""
  [mpcrl-mpc]=""
  [mpcrl-recordings]=""
  [mpcrl-learn]="mpcrl-sim mpcrl-mpc"
)
for pkg in "${!allowed_ws[@]}"; do
  deps=$(direct "$pkg") || { say "cargo tree failed for $pkg"; exit 2; }
  for d in $(grep -E '^mpcrl-' <<<"$deps" || true); do
    if ! grep -qw -- "$d" <<<"${allowed_ws[$pkg]}"; then
      say "$pkg must not depend on $d"; fail=1
    fi
  done
  bad=$(all "$pkg" | grep -E '^(egui|eframe|egui_[a-z_]+|egui-[a-z]+|wgpu|wgpu-[a-z]+|winit|rerun|re_[a-z_]+)$' || true)
  if [ -n "$bad" ]; then say "$pkg pulls GUI/rerun crates (only mpcrl-app may): $(echo $bad)"; fail=1; fi
done
for pkg in mpcrl-mpc mpcrl-learn mpcrl-recordings mpcrl-app; do
  if direct "$pkg" | grep -qx rapier3d; then say "$pkg uses rapier3d directly (only mpcrl-sim may)"; fail=1; fi
done
for pkg in mpcrl-sim mpcrl-learn mpcrl-recordings mpcrl-app; do
  if direct "$pkg" | grep -qx clarabel; then say "$pkg uses clarabel directly (only mpcrl-mpc may)"; fail=1; fi
done
if [ $fail -eq 0 ]; then say "ok"; fi
exit $fail
