#!/usr/bin/env python3
"""How much slower the first render of each frame is than the same
rank's other renders, from an `ivr render --trace` timeline of many
frames (in process, the ranks render in turn): the median over frames
(the first two skipped) of the first render's excess over its rank's
median render, beside the same for the renders after it.

    ivr render --dataset skull --ranks 8 --size 1024,1024 --views FILE \
        --out 'o/%02d.png' --trace t.json
    scripts/first_render.py t.json
"""
import json
import statistics as st
import sys

ev = json.load(open(sys.argv[1]))
ev = ev["traceEvents"] if isinstance(ev, dict) else ev
renders = [e for e in ev if e.get("ph") == "X" and e["name"] == "render"]
by_frame = {}
for r in renders:
    by_frame.setdefault(r["args"]["frame"], []).append(r)
med = {
    p: st.median(r["dur"] for r in renders if r["pid"] == p)
    for p in {r["pid"] for r in renders}
}
first, rest = [], []
for f in sorted(by_frame)[2:]:
    rs = sorted(by_frame[f], key=lambda r: r["ts"])
    first.append((rs[0]["dur"] - med[rs[0]["pid"]]) / 1000)
    rest += [(r["dur"] - med[r["pid"]]) / 1000 for r in rs[1:]]
if not first:
    sys.exit("first_render.py: the trace needs at least three frames")
print(
    f"first render of a frame: {st.median(first):+.2f} ms over its rank's median; "
    f"the others: {st.median(rest) if rest else 0.0:+.2f} ms; "
    f"rank median {st.median(med.values()) / 1000:.1f} ms"
)
