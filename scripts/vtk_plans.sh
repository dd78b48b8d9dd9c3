#!/bin/sh
# One run of the VTK comparison of #16 with and without plans: a fresh
# `ivr tune` of the standard scene, of hipip and of the shockwave (128³),
# then `scripts/compare_vtk.py` on the issue's three scenes (skull 256³ at
# 1024², hipip 68³ and shockwave 128³ at 512²; 5 rounds of 5 frames) with
# no plan, with the standard scene's plan and with each scene's own plan
# (the standard scene is the skull's own). The volumes are exported from
# the built-in datasets into DIR (kept between runs); the plans go there
# too, and `IVR_PLAN` points at a file that does not exist, so "no plan"
# is none whatever the user's default plan. Stops at the first failure
# with its message. Needs PyPI `vtk` and `numpy`.
#
#   scripts/vtk_plans.sh [DIR]      (IVR= the binary; default target/release/ivr)
set -eu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DIR=${1:-${TMPDIR:-/tmp}/ivr_vtk}
IVR=${IVR:-$ROOT/target/release/ivr}
IVR_PLAN="$DIR/no-such-plan.json"
export IVR_PLAN
mkdir -p "$DIR"
out="$DIR/last.out"
[ -f "$DIR/skull.raw" ] || "$IVR" export --dataset skull --out "$DIR/skull.raw"
[ -f "$DIR/hipip.raw" ] || "$IVR" export --dataset hipip --out "$DIR/hipip.raw"
[ -f "$DIR/shockwave.raw" ] || "$IVR" export --dataset shockwave --synth-size 128 --out "$DIR/shockwave.raw"
# ivr tune [FLAGS] into plan $1, printing its summary line.
tune() {
  plan=$1; shift
  if ! "$IVR" tune "$@" --out "$DIR/$plan.json" >"$out" 2>&1; then
    cat "$out" >&2
    exit 1
  fi
  grep "ivr tune: best" "$out"
}
tune plan_std
tune plan_hipip --dataset hipip
tune plan_sw --dataset shockwave --synth-size 128
# compare_vtk.py on volume $1 (dims $2, image edge $3), plan file $4 or "".
vtk_cmp() {
  vol=$1; dims=$2; size=$3; plan=$4
  set -- python3 "$ROOT/scripts/compare_vtk.py" --ivr "$IVR" --volume "$DIR/$vol.raw" \
    --dims "$dims" --size "$size" --tf "$vol" --repeat 5 --rounds 5
  [ -z "$plan" ] || set -- "$@" --plan "$DIR/$plan.json"
  if ! "$@" >"$out" 2>&1; then
    cat "$out" >&2
    exit 1
  fi
  tail -4 "$out"
}
for p in none std own; do
  echo "== plan: $p"
  case $p in
    none) sk=""; hp=""; sw="" ;;
    std) sk=plan_std; hp=plan_std; sw=plan_std ;;
    own) sk=""; hp=plan_hipip; sw=plan_sw ;;
  esac
  [ "$p" = own ] || vtk_cmp skull 256,256,256 1024 "$sk"
  vtk_cmp hipip 68,68,68 512 "$hp"
  vtk_cmp shockwave 128,128,128 512 "$sw"
done
