#!/usr/bin/env bash
# The README's "Big data on a cluster" table: `ivr prepare` of procedural
# raw volumes (scripts/big_volume.sh) for N = 8 at i = 0 and 3 (tent),
# wall time, input MB/s and peak RSS, one row per run.
# Usage: scripts/bigdata_table.sh EDGE... (e.g. 512 1024); needs /usr/bin/time.
# BEFORE=/path/to/an/older/ivr adds its run of each case, taken right after
# this build's (so both see the same machine state), and checks that both
# wrote the same files (`cmp`). ROUNDS=K repeats each pair K times and
# prints every run.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
work=${IVR_BIG_DIR:-/tmp/ivr-big}
rounds=${ROUNDS:-1}
mkdir -p "$work"
echo "CPU: $(lscpu | grep 'Model name' | sed 's/.*: *//'); $(target/release/ivr --version | sed 's/.*prepare row loops: /prepare row loops: /; s/)$//')"
run() { # BIN OUT RAW EDGE I -> "seconds peak_kb"; a failed prepare stops the script
  rm -rf "$2"
  if ! /usr/bin/time -f "%e %M" -o "$work/t" "$1" prepare --volume "$3" \
    --dims "$4,$4,$4" --ranks 8 --interleave "$5" --filter tent --out "$2" >/dev/null 2>"$work/err"; then
    echo "prepare failed: $1 $3 i=$5: $(tail -1 "$work/err")" >&2
    kill -TERM $$
  fi
  cat "$work/t"
}
mbs() { awk -v m="$1" -v s="$2" 'BEGIN{printf "%.0f", m/s}'; }
mbk() { awk -v k="$1" 'BEGIN{printf "%.0f", k*1024/1e6}'; }
if [ -n "${BEFORE:-}" ]; then
  echo "| input | N | i | filter | before s | before MB/s | before peak RSS MB | now s | now MB/s | now peak RSS MB | same files |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
else
  echo "| input | N | i | filter | prepare s | input MB/s | peak RSS MB |"
  echo "|---|---|---|---|---|---|---|"
fi
for e in "$@"; do
  raw="$work/v$e.raw"
  [ -f "$raw" ] || scripts/big_volume.sh "$e" "$raw" 2>/dev/null
  mb=$(echo "$e" | awk '{printf "%.0f", $1*$1*$1/1e6}')
  for i in 0 3; do
    for _ in $(seq "$rounds"); do
      read -r s kb <<< "$(run target/release/ivr "$work/p$e-$i" "$raw" "$e" "$i")"
      if [ -n "${BEFORE:-}" ]; then
        read -r bs bkb <<< "$(run "$BEFORE" "$work/b$e-$i" "$raw" "$e" "$i")"
        same=yes
        [ "$(ls "$work/b$e-$i")" = "$(ls "$work/p$e-$i")" ] || same=NO
        for f in "$work/b$e-$i"/*; do cmp -s "$f" "$work/p$e-$i/$(basename "$f")" || same=NO; done
        rm -rf "$work/b$e-$i"
        echo "| $e³ u8 ($mb MB) | 8 | $i | tent | $bs | $(mbs "$mb" "$bs") | $(mbk "$bkb") | $s | $(mbs "$mb" "$s") | $(mbk "$kb") | $same |"
      else
        echo "| $e³ u8 ($mb MB) | 8 | $i | tent | $s | $(mbs "$mb" "$s") | $(mbk "$kb") |"
      fi
    done
  done
done
