#!/usr/bin/env python3
"""Reads an `ivr render --trace` file (Chrome trace-event JSON, #10).

    scripts/trace_table.py TRACE.json [FRAME]

Prints (1) the per-rank span table of one frame (default: the middle one):
start and duration of every stage in ms, on the trace's aligned clock;
(2) per rank, the steady state from the spans: the median time between the
ends of two consecutive frames' gathers (the frame period), the median
render and composite + convert + gather, their max and sum, the period
over the max, how much of the compositing half ran while the same rank
was rendering (overlap), and the period over max(the slowest rank's
render, this rank's compositing half): a frame cannot end before its
slowest rank has rendered it. In process the ranks' renders take turns,
so there the period is their sum, not any one rank's. No dependencies beyond Python 3.
"""
import json
import sys
from collections import defaultdict

STAGES = ["load", "render", "composite", "convert", "gather", "rearrange", "write"]
COMM = ("composite", "convert", "gather")


def median(v):
    v = sorted(v)
    return v[len(v) // 2] if v else 0.0


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    doc = json.load(open(sys.argv[1]))
    spans = [e for e in doc["traceEvents"] if e.get("ph") == "X"]
    frames = sorted({e["args"]["frame"] for e in spans})
    ranks = sorted({e["pid"] for e in spans})
    f = int(sys.argv[2]) if len(sys.argv) > 2 else frames[len(frames) // 2]
    by = defaultdict(list)
    for e in spans:
        by[(e["pid"], e["args"]["frame"], e["name"])].append(e)
    print(f"frame {f} of {len(frames)}, {len(ranks)} ranks; start+duration in ms")
    print("rank," + ",".join(STAGES))
    for r in ranks:
        cells = []
        for s in STAGES:
            ev = by.get((r, f, s))
            cells.append(
                f"{ev[0]['ts'] / 1e3:.2f}+{sum(x['dur'] for x in ev) / 1e3:.2f}" if ev else ""
            )
        print(f"{r}," + ",".join(cells))
    print()
    print("rank,period ms,render ms,composite+convert+gather ms,max ms,sum ms,period/max,overlap %,period/max with the slowest render")
    # A frame cannot end before its slowest rank has rendered it: the
    # last column compares with max(slowest rank's render, own half).
    slowest = median(
        [max(sum(x["dur"] for x in by.get((q, k, "render"), [])) for q in ranks) for k in frames[1:]]
    )
    for r in ranks:
        ends, rend, comm, hidden, total = [], [], [], 0.0, 0.0
        renders = [(e["ts"], e["ts"] + e["dur"]) for e in spans if e["pid"] == r and e["name"] == "render"]
        for k in frames:
            g = by.get((r, k, "gather"))
            if g:
                ends.append(g[0]["ts"] + g[0]["dur"])
            rend.append(sum(x["dur"] for x in by.get((r, k, "render"), [])))
            c = [x for s in COMM for x in by.get((r, k, s), [])]
            comm.append(sum(x["dur"] for x in c))
            for x in c:
                a, b = x["ts"], x["ts"] + x["dur"]
                total += b - a
                hidden += sum(max(0.0, min(b, re) - max(a, rs)) for rs, re in renders)
        gaps = [b - a for a, b in zip(ends[1:], ends[2:])]  # the first frame fills the pipeline
        p, rm, cm = median(gaps), median(rend[1:]), median(comm[1:])
        mx = max(rm, cm)
        print(
            f"{r},{p / 1e3:.2f},{rm / 1e3:.2f},{cm / 1e3:.2f},{mx / 1e3:.2f},{(rm + cm) / 1e3:.2f},"
            f"{p / mx if mx else 0:.3f},{100 * hidden / total if total else 0:.0f},"
            f"{p / max(slowest, cm) if max(slowest, cm) else 0:.3f}"
        )


main()
