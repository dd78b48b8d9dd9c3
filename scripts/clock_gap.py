#!/usr/bin/env python3
"""The wall clock against the CPU clocks of the same renders (#14), from
the stats of a multi-frame run (`ivr render ... --ranks N --views V
--stats S.jsonl`, one JSON object per frame): how far each rank's
`render_s` is from its `render_cpu_s` (the workers' CPU seconds shared
among them, kernel/src/cpu_clock.rs), how much each clock varies from
frame to frame for the same rank (the median over ranks of the
coefficient of variation), and the median per-frame imbalance
(max - mean)/max on each. Frames before SKIP are left out.

    scripts/clock_gap.py S.jsonl [SKIP]
    e.g. T=$(mktemp -d); for k in $(seq 40); do echo 30,20; done > $T/v.txt
         target/release/ivr render --dataset skull --ranks 64 --size 1024,1024 \\
             --views $T/v.txt --out $T/%03d.png --stats $T/s.jsonl
         scripts/clock_gap.py $T/s.jsonl 10
"""
import json, statistics as st, subprocess, sys

path = sys.argv[1]
skip = int(sys.argv[2]) if len(sys.argv) > 2 else 0
rows = [json.loads(l) for l in open(path)][skip:]
if not rows or "render_cpu_s" not in rows[0]:
    sys.exit(f"{path}: no frames with render_cpu_s after the first {skip}")
ranks = len(rows[0]["render_s"])
cpu = subprocess.run(["sh", "-c", "lscpu | grep 'Model name' | sed 's/.*: *//'"],
                     capture_output=True, text=True).stdout.strip()
gap = sorted(1000 * (r["render_s"][k] - r["render_cpu_s"][k]) for r in rows for k in range(ranks))
q = lambda p: gap[min(len(gap) - 1, int(p * len(gap)))]
print(f"cpu: {cpu}; {len(rows)} frames x {ranks} ranks; wall median "
      f"{1000 * st.median(r['render_s'][k] for r in rows for k in range(ranks)):.2f} ms")
print(f"wall - cpu ms: p10 {q(0.1):.2f} p50 {q(0.5):.2f} p90 {q(0.9):.2f} p99 {q(0.99):.2f} max {gap[-1]:.2f}")
for key, name in [("render_s", "wall"), ("render_cpu_s", "cpu")]:
    cv = [st.pstdev(x) / st.mean(x) for x in ([r[key][k] for r in rows] for k in range(ranks))
          if st.mean(x) > 0]
    imb = [100 * (max(r[key]) - st.mean(r[key])) / max(r[key]) for r in rows if max(r[key]) > 0]
    print(f"{name}: frame-to-frame CV of a rank {st.median(cv):.3f}, per-frame imbalance median {st.median(imb):.1f} %")
