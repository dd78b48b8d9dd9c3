#!/usr/bin/env bash
# The README's "Big data on a cluster" table: `ivr prepare` of procedural
# raw volumes (scripts/big_volume.sh) for N = 8 at i = 0 and 3 (tent),
# wall time, input MB/s and peak RSS, one row per run.
# Usage: scripts/bigdata_table.sh EDGE... (e.g. 512 1024); needs /usr/bin/time.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
work=${IVR_BIG_DIR:-/tmp/ivr-big}
mkdir -p "$work"
echo "CPU: $(lscpu | grep 'Model name' | sed 's/.*: *//')"
echo "| input | N | i | filter | prepare s | input MB/s | peak RSS MB |"
echo "|---|---|---|---|---|---|---|"
for e in "$@"; do
  raw="$work/v$e.raw"
  [ -f "$raw" ] || scripts/big_volume.sh "$e" "$raw" 2>/dev/null
  for i in 0 3; do
    rm -rf "$work/p$e-$i"
    /usr/bin/time -f "%e %M" -o "$work/t" target/release/ivr prepare --volume "$raw" \
      --dims "$e,$e,$e" --ranks 8 --interleave "$i" --filter tent --out "$work/p$e-$i" >/dev/null 2>&1
    read -r s kb < "$work/t"
    mb=$(echo "$e" | awk '{printf "%.0f", $1*$1*$1/1e6}')
    echo "| $e³ u8 ($mb MB) | 8 | $i | tent | $s | $(awk -v m="$mb" -v s="$s" 'BEGIN{printf "%.0f", m/s}') | $(awk -v k="$kb" 'BEGIN{printf "%.0f", k*1024/1e6}') |"
  done
done
