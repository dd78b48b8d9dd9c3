#!/usr/bin/env python3
"""Flag sets of one ivr binary side by side (#16): the issue's three scenes
(skull 256³ at 1024², hipip 68³ and shockwave 128³ at 512², view 30,20),
every variant rendered with `--repeat 7` in turn for ROUNDS rounds (so the
machine's drift falls on all of them), the median of the rounds' render_s
per variant, its ratio to the first variant, and whether the images are
the same bytes. KEY=render_cpu_s ranks by the workers' CPU clocks.

    scripts/compare_variants.py IVR ROUNDS "FLAGS A" "FLAGS B" ...
    e.g. scripts/compare_variants.py target/release/ivr 7 \\
        "--isa avx2-loads --brick 16 --packet 8" "--isa avx512-loads --brick 16 --packet 16"
"""
import json
import os
import shlex
import statistics as st
import subprocess
import sys
import tempfile

if len(sys.argv) < 4:
    sys.exit(__doc__)
ivr, rounds, variants = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
key = os.environ.get("KEY", "render_s")
scenes = [
    ("skull 256³ at 1024²", "--dataset skull --size 1024,1024 --view 30,20"),
    ("hipip 68³ at 512²", "--dataset hipip --size 512,512 --view 30,20"),
    ("shockwave 128³ at 512²", "--dataset shockwave --synth-size 128 --size 512,512 --view 30,20"),
]
cpu = subprocess.run("lscpu | grep 'Model name'", shell=True, capture_output=True,
                     text=True).stdout.split(":", 1)[-1].strip()
print(f"cpu: {cpu}; median of {rounds} rounds of {key} (--repeat 7 each)")
print("scene,variant,s,vs first,images")
with tempfile.TemporaryDirectory() as d:
    for name, sc in scenes:
        times = {v: [] for v in variants}
        images = {}
        for _ in range(rounds):
            for i, v in enumerate(variants):
                out, js = f"{d}/{i}.png", f"{d}/{i}.json"
                subprocess.run([ivr, "render", *shlex.split(sc), *shlex.split(v), "--repeat", "7",
                                "--out", out, "--stats", js], check=True, capture_output=True)
                s = json.load(open(js))[key]
                times[v].append(s[0] if isinstance(s, list) else s)
                images[v] = open(out, "rb").read()
        base = st.median(times[variants[0]])
        for v in variants:
            m = st.median(times[v])
            same = "same" if images[v] == images[variants[0]] else "differ"
            print(f"{name},{v},{m:.4f},{m / base:.3f},{same}")
