#!/usr/bin/env python3
"""How well candidate work models predict rank render times (#14): for
skull, hipip and shockwave at 1024² in process (N = 8 and 64, both Kd
splits, three runs each), each rank's median render on its workers' CPU
clocks over its work evaluated + E·skipped + R·pixels; prints, per scene
and candidate (E, R), the median deviation of that rate from the scene's
mean (0 = the model predicts every rank's time up to one factor), then
the mean over the scenes. The candidates are EMPTY_COST, RAY_COST and
CELL_COST choices (driver/src/prepare/balance.rs). IVR overrides the binary.

    scripts/balance_check.py [E,R[,C] ...]
"""
import json, os, statistics as st, subprocess, sys, tempfile

ivr = os.environ.get("IVR", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "target", "release", "ivr"))
cands = [tuple(float(x) for x in a.split(",")) for a in sys.argv[1:]] or [
    (0.05, 12), (0.05, 10), (0.1, 10), (0.1, 12), (0.05, 15), (0.05, 8), (0.25, 0)]
cands = [c if len(c) == 3 else (c[0], c[1], c[0]) for c in cands]
res = {c: [] for c in cands}
cpu = [l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")][0]
print(f"cpu: {cpu}; candidates (E, R, C): {cands}")
with tempfile.TemporaryDirectory() as t:
    for d in ["skull", "hipip", "shockwave"]:
        for n in [8, 64]:
            for b in ["cost", "voxels"]:
                runs = []
                for k in range(3):
                    subprocess.run([ivr, "render", "--dataset", d, "--ranks", str(n), "--size", "1024,1024",
                                    "--balance", b, "--out", f"{t}/e.png", "--stats", f"{t}/e.json"],
                                   check=True, capture_output=True)
                    runs.append(json.load(open(f"{t}/e.json")))
                s = runs[0]
                line = f"{d},{n},{b}:"
                for (e, r, cc) in cands:
                    rate = []
                    for q in range(n):
                        c = st.median([x["render_cpu_s"][q] for x in runs])
                        cs = (s.get("cell_skipped") or [0] * n)[q]
                        w = (s["evaluated"][q] + e * (s["walked"][q] - s["evaluated"][q] - cs) + cc * cs
                             + r * s.get("rays", s["partial_pixels"])[q])
                        rate.append(c / w)
                    m = st.mean(rate)
                    dev = 100 * st.median([abs(x / m - 1) for x in rate])
                    res[(e, r, cc)].append(dev)
                    line += f" {dev:.1f}"
                print(line, flush=True)
for c in cands:
    print(f"E {c[0]}, R {c[1]}, C {c[2]}: mean of the median deviations {st.mean(res[c]):.2f} %")
