#!/usr/bin/env bash
# Kernel speed table (issue #3): both builds, 1 and 2 threads, skipping on
# and off, the scalar and reference paths for scale. Prints Markdown.
# Usage: scripts/kernel_table.sh [repeat]   (run on an idle machine)
set -euo pipefail
cd "$(dirname "$0")/.."
R=${1:-5}
cargo build --release -q
RUSTFLAGS="-C target-cpu=x86-64-v3" CARGO_TARGET_DIR=target/v3 cargo build --release -q
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "| build | scene | path | skip | threads | frame s | Msamples/s | per thread | evaluated % |"
echo "|---|---|---|---|---|---|---|---|---|"
run() { # build bin scene-args label path skip threads repeat
  local build=$1 bin=$2 scene=$3 label=$4 path=$5 skip=$6 t=$7 r=$8
  $bin render $scene --path "$path" --skip "$skip" --threads "$t" --repeat "$r" \
    --out "$tmp/o.png" --stats "$tmp/s.json" 2>/dev/null
  python3 - "$tmp/s.json" "$build" "$label" "$path" "$skip" "$t" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
b, label, path, skip, t = sys.argv[2:]
ev = 100.0 * s["samples_evaluated"] / max(s["samples_total"], 1)
print(f"| {b} | {label} | {path} | {skip} | {t} | {s['render_s_max']:.3f} | {s['msamples_per_s']:.1f} | {s['msamples_per_s_per_thread']:.1f} | {ev:.0f} |")
PY
}
for build in portable v3; do
  bin=target/release/ivr
  [ $build = v3 ] && bin=target/v3/release/ivr
  for sc in "hipip512|--dataset hipip --size 512,512" "skull1024|--dataset skull --size 1024,1024 --view 250,10"; do
    label=${sc%%|*}; args=${sc#*|}
    for t in 1 2; do
      for skip in on off; do run $build $bin "$args" $label simd $skip $t "$R"; done
      run $build $bin "$args" $label scalar off $t 1
    done
  done
done
# The reference renderer, for the ≥ 5× comparison (one frame, 2 threads).
run v3 target/v3/release/ivr "--dataset hipip --size 512,512" hipip512 reference off 2 1
run v3 target/v3/release/ivr "--dataset skull --size 1024,1024 --view 250,10" skull1024 reference off 2 1
