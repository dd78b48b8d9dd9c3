#!/usr/bin/env bash
# Generates a procedural u8 (or u16) raw volume EDGE³ (e.g. 1024 → 1 GiB,
# 2048 → 8 GiB at u8) for the big-data measurements (README, "Big data on
# a cluster") and the 8- vs 16-bit ones (scripts/voxel16_table.sh). Never
# commit the output.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] && [ $# -le 3 ] || { echo "usage: $0 EDGE OUT.raw [u8|u16]" >&2; exit 2; }
cargo run --release --quiet --example big_volume -- "$@"
