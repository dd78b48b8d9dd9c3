#!/bin/sh
# The gradient estimators side by side (`--normals central|cell`, #16):
# the median render_s of ROUNDS runs of `--repeat 5` each, central and
# cell alternating so that the machine's drift falls on both, and how far
# the cell image is from the central one (`ivr compare`: SSIM, PSNR, the
# largest channel difference in 8-bit levels) — the speed charted against
# what it costs in the image.
#
#   scripts/normals_table.sh [ROUNDS] [IVR] [EXTRA]
#
# EXTRA: more flags for both (e.g. "--isa portable").
set -eu
N=${1:-5}; IVR=${2:-target/release/ivr}; EXTRA=${3:-}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); $IVR $EXTRA; median of $N rounds of --repeat 5"
echo "scene,central s,cell s,cell/central,ssim,psnr dB,max_abs"
for sc in "skull 256³ at 1024²|--dataset skull --size 1024,1024 --view 30,20" \
          "hipip 68³ at 512²|--dataset hipip --size 512,512 --view 30,20" \
          "shockwave 128³ at 512²|--dataset shockwave --synth-size 128 --size 512,512 --view 30,20" \
          "head CT 256²×113 at 1024²|--dataset head --size 1024,1024 --view 30,20"; do
  label=${sc%%|*}; args=${sc#*|}; ra=""; rb=""
  for _ in $(seq "$N"); do
    for n in central cell; do
      # shellcheck disable=SC2086
      "$IVR" render $args $EXTRA --normals $n --repeat 5 --out "$tmp/$n.png" --stats "$tmp/$n.json" 2>/dev/null
    done
    ra="$ra $(python3 -c "import json,sys;print(json.load(open(sys.argv[1]))['render_s'][0])" "$tmp/central.json")"
    rb="$rb $(python3 -c "import json,sys;print(json.load(open(sys.argv[1]))['render_s'][0])" "$tmp/cell.json")"
  done
  m=$("$IVR" compare "$tmp/cell.png" "$tmp/central.png" --json)
  python3 - "$label" "$ra" "$rb" "$m" <<'PY'
import json, statistics as st, sys
label, ra, rb, m = sys.argv[1:]
a = st.median(float(x) for x in ra.split()); b = st.median(float(x) for x in rb.split())
m = json.loads(m)
print(f"{label},{a:.4f},{b:.4f},{b / a:.3f},{m['ssim']:.4f},{m['psnr_db']:.2f},{m['max_abs']}")
PY
done
