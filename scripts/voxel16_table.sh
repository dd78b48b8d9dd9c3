#!/usr/bin/env bash
# 8- vs 16-bit voxels (#12), side by side in one run on this machine:
# render time, samples/s and memory of each width, and each image's PSNR
# against the f64 reference of the 16-bit data (`--path reference`), on
# the shipped CT head (12-bit i16) and a procedural 16-bit volume.
#   scripts/voxel16_table.sh [EDGE]      (EDGE of the procedural volume, default 256)
# Writes the images to $OUT (default /tmp/ivr-voxel16).
set -euo pipefail
cd "$(dirname "$0")/.."
EDGE=${1:-256}
OUT=${OUT:-/tmp/ivr-voxel16}
mkdir -p "$OUT"
cargo build --release --quiet
IVR=target/release/ivr
lscpu | grep 'Model name'
field() { python3 -c "import json,sys; v=json.load(open(sys.argv[1]))[sys.argv[2]]; print(v[0] if isinstance(v,list) else v)" "$1" "$2"; }
psnr() { $IVR compare "$1" "$2" | sed -n 's/^psnr_db=//p'; }

echo "## CT head (data/headsq_64x64x93_int16.nhdr), 512², view 90,0, up 0,0,-1"
echo "| tf | voxel | render s (median of 5) | Msamples/s | resident bytes | PSNR vs f64 reference of u16 (dB) |"
echo "|---|---|---|---|---|---|"
HEAD=data/headsq_64x64x93_int16.nhdr
for tf in head_band head_skin; do
  common=(render --volume "$HEAD" --tf "scripts/tf/$tf.tf" --view 90,0 --up 0,0,-1 --size 512,512)
  $IVR "${common[@]}" --voxel u16 --path reference -o "$OUT/head_${tf}_ref.png" 2>/dev/null
  for v in u8 u16; do
    $IVR "${common[@]}" --voxel "$v" --repeat 5 -o "$OUT/head_${tf}_$v.png" --stats "$OUT/head_${tf}_$v.json" 2>/dev/null
    echo "| $tf | $v | $(field "$OUT/head_${tf}_$v.json" render_s) | $(field "$OUT/head_${tf}_$v.json" msamples_per_s) | $(field "$OUT/head_${tf}_$v.json" resident_bytes) | $(psnr "$OUT/head_${tf}_$v.png" "$OUT/head_${tf}_ref.png") |"
  done
done
# The skin's rings (docs/voxel16_head_skin.png): the same at both widths,
# the thin ones gone at a tenth of the step.
$IVR render --volume "$HEAD" --tf scripts/tf/head_skin.tf --view 90,0 --up 0,0,-1 --size 512,512 \
  --voxel u16 --step 0.05 -o "$OUT/head_skin_fine.png" 2>/dev/null
echo
echo "skin rings: u8 vs u16 at step 0.5: PSNR $(psnr "$OUT/head_head_skin_u8.png" "$OUT/head_head_skin_u16.png") dB;" \
  "u16 step 0.5 vs step 0.05: PSNR $(psnr "$OUT/head_head_skin_u16.png" "$OUT/head_skin_fine.png") dB"

echo
echo "## procedural ${EDGE}³ u16 (scripts/big_volume.sh $EDGE OUT u16), view 30,20"
RAW="$OUT/shells${EDGE}_u16.raw"
[ -f "$RAW" ] || scripts/big_volume.sh "$EDGE" "$RAW" u16
printf 'NRRD0004\ntype: ushort\ndimension: 3\nsizes: %s %s %s\nendian: little\nencoding: raw\ndata file: %s\n' \
  "$EDGE" "$EDGE" "$EDGE" "$(basename "$RAW")" > "$OUT/shells${EDGE}.nhdr"
V="$OUT/shells${EDGE}.nhdr"
echo "| size | voxel | render s (median of 5) | Msamples/s | resident bytes | peak RSS MB | PSNR vs f64 reference of u16 at 512² (dB) |"
echo "|---|---|---|---|---|---|---|"
$IVR render --volume "$V" --range 0,65535 --tf scripts/tf/shells_band.tf --voxel u16 --path reference --size 512,512 -o "$OUT/shells_ref.png" 2>/dev/null
for v in u8 u16; do
  $IVR render --volume "$V" --range 0,65535 --tf scripts/tf/shells_band.tf --voxel "$v" --size 512,512 -o "$OUT/shells_$v.png" 2>/dev/null
  p=$(psnr "$OUT/shells_$v.png" "$OUT/shells_ref.png")
  for size in 1024; do
    $IVR render --volume "$V" --range 0,65535 --tf scripts/tf/shells_band.tf --voxel "$v" --size $size,$size --repeat 5 -o "$OUT/shells_${v}_$size.png" --stats "$OUT/s.json" 2>/dev/null
    echo "| ${size}² | $v | $(field "$OUT/s.json" render_s) | $(field "$OUT/s.json" msamples_per_s) | $(field "$OUT/s.json" resident_bytes) | $(( $(field "$OUT/s.json" peak_rss_bytes) / 1000000 )) | $p |"
  done
done
