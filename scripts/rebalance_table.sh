#!/bin/sh
# Re-balancing between frames (#14): one view rendered F times in one
# run, in process, i = 0, 1024², with the first split kept
# (`--rebalance off`) and with the planes moved from the measured render
# times (`--rebalance time`), from the same renders on the workers' CPU
# clocks (`cpu`) or from the kernel's work counts (`work`).
# Over the frames after the first S (the steady state): the median of
# the per-frame imbalance (max − mean)/max of the render times (what a
# frame waits for, timing noise included) on the wall clock and on the
# CPU clocks (`cpu_imbalance_pct`), the imbalance of each rank's
# median time (the split's own, noise removed), the median slowest and
# mean rank render, the median emulated frame, the plane moves of the
# whole run and the seconds the slowest rank spent reloading moved
# shares (summed over the frames).
#
#   scripts/rebalance_table.sh [F] [S] [DATASETS] [RANKS] [MODES] [EXTRA FLAGS...]
#   e.g. scripts/rebalance_table.sh 48 16 "skull hipip shockwave head" "8 64" "off time cpu work"
# With ORBIT=1 the F frames are an orbit (--orbit F, the view turning
# 360/F degrees a frame) instead of one view: the split must follow.
set -eu
F=${1:-48}
S=${2:-16}
DATASETS=${3:-skull hipip shockwave}
RANKS=${4:-8 64}
MODES=${5:-off time cpu work}
[ $# -ge 5 ] && shift 5 || shift $#
IVR=${IVR:-$(cd "$(dirname "$0")/.." && pwd)/target/release/ivr}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
for k in $(seq "$F"); do echo "30,20"; done >"$T/views.txt"
if [ "${ORBIT:-0}" = 1 ]; then
  FRAMES="--orbit $F --view 30,20"
  WHAT="an orbit of $F frames from view 30,20"
else
  FRAMES="--views $T/views.txt"
  WHAT="view 30,20 $F times"
fi
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); in process, i = 0, 1024², $WHAT, steady state after $S; extra flags: $*"
echo "dataset,N,rebalance,imbalance per frame %,by cpu clock %,imbalance of rank medians %,render max ms,render mean ms,emulated frame ms,moves,reload s"
for d in $DATASETS; do
  for n in $RANKS; do
    for m in $MODES; do
      rm -rf "$T/o" && mkdir "$T/o"
      "$IVR" render --dataset "$d" --ranks "$n" --size 1024,1024 $FRAMES \
        --rebalance "$m" "$@" --out "$T/o/%03d.png" --stats "$T/s.jsonl" >/dev/null 2>&1
      python3 - "$d" "$n" "$m" "$T/s.jsonl" "$S" <<'PY'
import json, sys, statistics as st
d, n, m, path, skip = sys.argv[1:]
rows = [json.loads(l) for l in open(path)]
steady = rows[int(skip):]
ranks = len(rows[0]["render_s"])
med = [st.median(r["render_s"][k] for r in steady) for k in range(ranks)]
imb = 100 * (max(med) - st.mean(med)) / max(med)
print(f"{d},{n},{m},{st.median(r['load_imbalance_pct'] for r in steady):.1f},"
      f"{st.median(r.get('cpu_imbalance_pct', float('nan')) for r in steady):.1f},{imb:.1f},"
      f"{1000 * st.median(r['render_s_max'] for r in steady):.1f},{1000 * st.mean(med):.1f},"
      f"{1000 * st.median(r['frame_s_emulated'] for r in steady):.1f},{rows[-1]['rebalances']},"
      f"{sum(r['reload_s_max'] for r in rows):.3f}")
PY
    done
  done
done
