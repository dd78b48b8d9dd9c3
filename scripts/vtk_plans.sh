#!/bin/sh
# One run of the VTK comparison of #16 with and without plans: a fresh
# `ivr tune` of the standard scene, of hipip and of the shockwave (128³),
# then `scripts/compare_vtk.py` on the issue's three scenes (skull 256³ at
# 1024², hipip 68³ and shockwave 128³ at 512²; 5 rounds of 5 frames) with
# no plan, with the standard scene's plan and with each scene's own plan.
# The volumes are exported from the built-in datasets into DIR (kept
# between runs); plans go to DIR too. Needs PyPI `vtk` and `numpy`.
#
#   scripts/vtk_plans.sh [DIR]      (IVR= the binary; default target/release/ivr)
set -eu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DIR=${1:-${TMPDIR:-/tmp}/ivr_vtk}
IVR=${IVR:-$ROOT/target/release/ivr}
mkdir -p "$DIR"
[ -f "$DIR/skull.raw" ] || "$IVR" export --dataset skull --out "$DIR/skull.raw"
[ -f "$DIR/hipip.raw" ] || "$IVR" export --dataset hipip --out "$DIR/hipip.raw"
[ -f "$DIR/shockwave.raw" ] || "$IVR" export --dataset shockwave --synth-size 128 --out "$DIR/shockwave.raw"
"$IVR" tune --out "$DIR/plan_std.json" 2>&1 | grep "ivr tune: best"
"$IVR" tune --dataset hipip --out "$DIR/plan_hipip.json" 2>&1 | grep "ivr tune: best"
"$IVR" tune --dataset shockwave --synth-size 128 --out "$DIR/plan_sw.json" 2>&1 | grep "ivr tune: best"
cmp() {
  python3 "$ROOT/scripts/compare_vtk.py" --ivr "$IVR" --volume "$DIR/$1.raw" --dims "$2" \
    --size "$3" --tf "$1" --repeat 5 --rounds 5 $4 2>&1 | tail -4
}
for p in none std own; do
  echo "== plan: $p"
  case $p in
    none) sk=""; hp=""; sw="" ;;
    std) sk="--plan $DIR/plan_std.json"; hp=$sk; sw=$sk ;;
    own) sk=skip; hp="--plan $DIR/plan_hipip.json"; sw="--plan $DIR/plan_sw.json" ;;
  esac
  # The standard scene is the skull's own: its "own plan" is the standard one.
  [ "$sk" = skip ] || cmp skull 256,256,256 1024 "$sk"
  cmp hipip 68,68,68 512 "$hp"
  cmp shockwave 128,128,128 512 "$sw"
done
