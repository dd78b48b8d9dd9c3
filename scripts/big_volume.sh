#!/usr/bin/env bash
# Generates a procedural u8 raw volume EDGE³ (e.g. 1024 → 1 GiB, 2048 →
# 8 GiB) for the big-data measurements (README, "Big data on a cluster").
# Never commit the output.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -eq 2 ] || { echo "usage: $0 EDGE OUT.raw" >&2; exit 2; }
cargo run --release --quiet --example big_volume -- "$1" "$2"
