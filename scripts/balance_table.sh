#!/bin/sh
# Load balance of the Kd split (#14): the paper's voxel medians beside
# the cost medians (`--balance cost`), in process, i = 0, 1024², default
# view, per dataset and N: the slowest and the mean rank's render time
# (each rank's median over R runs), the imbalance (max − mean)/max of the
# paper's Figure 5 over those, the same on the workers' CPU clocks
# (`render_cpu_s`: without the time the VM's host did not run them), the
# same of each rank's work (evaluated samples + EMPTY_COST of the skipped
# ones + RAY_COST of the rays its kernel set up, driver/src/prepare/
# balance.rs: free of timing noise), the emulated frame time N nodes
# would see and the cost pass (median run); last, the imbalance of each
# rank's fastest run (the split's own on the wall clock: a run the VM's
# host interrupts is only ever slower).
#
#   scripts/balance_table.sh [R] [DATASETS] [RANKS] [EXTRA FLAGS...]
#   e.g. scripts/balance_table.sh 3 "skull hipip shockwave" "8 64"
set -eu
R=${1:-3}
DATASETS=${2:-skull hipip shockwave}
RANKS=${3:-8 64}
[ $# -ge 3 ] && shift 3 || shift $#
IVR=${IVR:-$(cd "$(dirname "$0")/.." && pwd)/target/release/ivr}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); in process, i = 0, 1024²; median of $R runs; extra flags: $*"
echo "dataset,N,balance,render max s,render mean s,imbalance %,CPU imbalance %,work imbalance %,emulated frame s,cost pass s,imbalance of fastest %"
for d in $DATASETS; do
  for n in $RANKS; do
    # voxels and cost alternate run by run, so the machine's drift falls
    # on both rows alike.
    for k in $(seq "$R"); do
      for b in voxels cost; do
        "$IVR" render --dataset "$d" --ranks "$n" --size 1024,1024 --balance "$b" "$@" \
          --out "$T/o.png" --stats "$T/$b$k.json" >/dev/null 2>&1
      done
    done
    for b in voxels cost; do
      python3 - "$d" "$n" "$b" "$T" "$R" <<'PY'
import json, sys, statistics as st
d, n, b, t, r = sys.argv[1:]
runs = [json.load(open(f"{t}/{b}{k}.json")) for k in range(1, int(r) + 1)]
# Each rank's median render time over the runs (timing noise is per run),
# then the imbalance of those; the frame time is the median run's.
per_rank = [st.median(x) for x in zip(*(s["render_s"] for s in runs))]
mx, mean = max(per_rank), st.mean(per_rank)
cpu = [st.median(x) for x in zip(*(s["render_cpu_s"] for s in runs))]
cpu_imb = 100 * (max(cpu) - st.mean(cpu)) / max(cpu)
fast = [min(x) for x in zip(*(s["render_s"] for s in runs))]
fast_imb = 100 * (max(fast) - st.mean(fast)) / max(fast)
runs.sort(key=lambda s: s["frame_s_emulated"])
s = runs[len(runs) // 2]
print(f"{d},{n},{b},{mx:.4f},{mean:.4f},{100 * (mx - mean) / mx:.1f},{cpu_imb:.1f},{s['work_imbalance_pct']:.1f},{s['frame_s_emulated']:.4f},{s['split_s']:.3f},{fast_imb:.1f}")
PY
    done
  done
done
