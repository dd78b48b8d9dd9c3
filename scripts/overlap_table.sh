#!/bin/sh
# Overlap (#10): the same orbit with --overlap off and on, side by side, in
# process and under mpirun, each with a --trace timeline. Prints per run the
# steady state ivr reported (seconds per frame, render and composite +
# convert + gather halves, their sum) and, from the trace's spans
# (scripts/trace_table.py), the worst rank's period over
# max(render, composite + convert + gather) and the share of the
# compositing half that ran beside a render of the same rank.
#
#   scripts/overlap_table.sh [FRAMES]        (default 16)
set -eu
K=${1:-16}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
IVR=${IVR:-$ROOT/target/release/ivr}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'), $(nproc) cores; orbits of $K frames"
echo "run,overlap,s/frame,render s,composite+gather s,sum s,s/frame / max,worst rank period/max (trace),worst rank period/max with the slowest render (trace),compositing beside a render %"
run() { # name overlap, then the command
  name=$1 ov=$2
  shift 2
  "$@" --orbit "$K" --overlap "$ov" --out "$T/f%04d.png" --trace "$T/t.json" 2>"$T/err"
  python3 "$ROOT/scripts/trace_table.py" "$T/t.json" >"$T/tab"
  python3 - "$T" "$name" "$ov" <<'PY'
import re, sys
t, name, ov = sys.argv[1:]
msg = open(f"{t}/err").read()
m = re.search(r"steady state ([0-9.]+) s per frame.*?render [^0-9]*([0-9.]+) s, composite \+ convert \+ gather max(?: \+ rearrange)? ([0-9.]+) s", msg)
p, r, c = (float(x) for x in m.groups())
rows = [l.split(",") for l in open(f"{t}/tab").read().split("\n\n")[1].strip().splitlines()[1:]]
worst = max(float(x[6]) for x in rows)
worst_slowest = max(float(x[8]) for x in rows)
hidden = sum(float(x[7]) for x in rows) / len(rows)
print(f"{name},{ov},{p:.4f},{r:.4f},{c:.4f},{r + c:.4f},{p / max(r, c):.3f},{worst:.3f},{worst_slowest:.3f},{hidden:.0f}")
PY
}
for ov in off on; do
  run "in process N=2, 1 render thread (a core spare), hipip 2048² step 4" "$ov" \
    "$IVR" render --ranks 2 --threads 1 --dataset hipip --size 2048,2048 --step 4
done
if command -v mpirun >/dev/null 2>&1; then
  for ov in off on; do
    run "mpirun -np 2, 1 render thread each (no core spare), hipip 2048² step 4" "$ov" \
      mpirun -np 2 "$IVR" render --threads 1 --dataset hipip --size 2048,2048 --step 4
  done
  for ov in off on; do
    run "mpirun -np 4 (oversubscribed), skull 512²" "$ov" \
      mpirun --oversubscribe -np 4 "$IVR" render --threads 1 --dataset skull --size 512,512
  done
fi
