#!/usr/bin/env python3
"""What a rank's render time follows (#14): renders skull, hipip and
shockwave at 1024² in process (N = 8 and 64, both Kd splits, views 30,20
and 250,10, twice each) and fits each rank's render time to the samples it
evaluated and the samples it skipped (least squares, no intercept), then
with the rays it set up as well, then with the samples its transparent-cell
mask passed over priced apart (`--cells`), then with the samples it shaded too
(relative errors). The
ratio b/a is the relative cost of a skipped sample, EMPTY_COST in
driver/src/prepare/balance.rs. Needs numpy; IVR overrides the binary;
CLOCK=cpu fits the renders on the workers' CPU clocks (`render_cpu_s`)
instead of the wall clock.

    scripts/balance_fit.py
"""
import json, os, subprocess, tempfile
import numpy as np

ivr = os.environ.get("IVR", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "target", "release", "ivr"))
clock = "render_cpu_s" if os.environ.get("CLOCK") == "cpu" else "render_s"
rows = []
with tempfile.TemporaryDirectory() as t:
    for d in ["skull", "hipip", "shockwave"]:
        for n in [8, 64]:
            for b in ["voxels", "cost"]:
                for view in ["30,20", "250,10"]:
                    for _ in range(2):
                        subprocess.run([ivr, "render", "--dataset", d, "--ranks", str(n), "--size", "1024,1024",
                                        "--balance", b, "--view", view, "--out", f"{t}/f.png",
                                        "--stats", f"{t}/f.json"], check=True, capture_output=True)
                        s = json.load(open(f"{t}/f.json"))
                        for r in range(n):
                            ev = s["evaluated"][r]
                            # Samples the cell mask passed over (`--cells`;
                            # absent before it): walked, not evaluated, and
                            # not in a skipped block. Column 3 is every
                            # sample not evaluated (skipped, as the model
                            # counted them before the mask), column 7 the
                            # block-skipped ones alone.
                            tr = (s.get("cell_skipped") or [0] * n)[r]
                            rows.append((d, s[clock][r], ev, s["walked"][r] - ev,
                                         s.get("rays", s["partial_pixels"])[r],
                                         (s.get("shaded") or [0] * n)[r], tr,
                                         s["walked"][r] - ev - tr))
cpu = [l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")][0]
print(f"cpu: {cpu}; {len(rows)} rank renders; clock {clock}")
for name, sel in [("all", rows)] + [(d, [r for r in rows if r[0] == d]) for d in ["skull", "hipip", "shockwave"]]:
    A = np.array([[r[2], r[3]] for r in sel], float)
    t = np.array([r[1] for r in sel])
    (a, b), *_ = np.linalg.lstsq(A, t, rcond=None)
    err = np.median(np.abs(A @ np.array([a, b]) - t) / t)
    print(f"{name}: {a * 1e9:.1f} ns per evaluated sample, {b * 1e9:.2f} ns per skipped, ratio {b / a:.2f}, median error {100 * err:.0f} %")
    def fit(cols):
        """Least squares of t over the row columns `cols`, in relative
        errors (rows over t: a rank of N = 64 counts as much as one of
        N = 8, as in an imbalance): the coefficients and the median
        relative error."""
        A = np.array([[r[c] for c in cols] for r in sel], float)
        x, *_ = np.linalg.lstsq(A / t[:, None], np.ones_like(t), rcond=None)
        return x, np.median(np.abs(A @ x - t) / t)

    # With a cost per ray set up (the stats' `rays`; before 5d39d3b every
    # pixel of the partial image, `partial_pixels`) as well.
    x3, err3 = fit([2, 3, 4])
    print(f"  + per ray: {x3[0] * 1e9:.1f} / {x3[1] * 1e9:.2f} / {x3[2] * 1e9:.1f} ns, median error {100 * err3:.1f} %;"
          f" EMPTY_COST {x3[1] / x3[0]:.3f}, RAY_COST {x3[2] / x3[0]:.1f}")
    # With the samples the cell mask passed over priced on their own
    # (CELL_COST; above they count as skipped).
    if any(r[6] for r in sel):
        x5, err5 = fit([2, 7, 6, 4])
        print(f"  + per transparent-cell sample: median error {100 * err5:.1f} %; EMPTY_COST {x5[1] / x5[0]:.3f},"
              f" CELL_COST {x5[2] / x5[0]:.3f}, RAY_COST {x5[3] / x5[0]:.1f}")
    # And the samples it shaded (the stats' `shaded`: opacity above zero),
    # priced on top of their evaluation.
    if any(r[5] for r in sel):
        x4, err4 = fit([2, 3, 4, 5])
        print(f"  + per shaded sample: median error {100 * err4:.1f} %; EMPTY_COST {x4[1] / x4[0]:.3f},"
              f" RAY_COST {x4[2] / x4[0]:.1f}, SHADE_COST {x4[3] / x4[0]:.2f}")
