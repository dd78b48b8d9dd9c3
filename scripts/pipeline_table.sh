#!/usr/bin/env bash
# Measures the pipeline table of issue 4: hipip and the skull stand-in at
# 1024², N in {1,2,4,8} x every i, in-process backend, 2 threads.
# Usage: scripts/pipeline_table.sh [OUTDIR]   (prints CSV to stdout)
set -euo pipefail
out=${1:-/tmp/ivr-table}
mkdir -p "$out"
ivr=${IVR:-target/release/ivr}
echo "dataset,N,i,render_s_max,composite_s,gather_s,frame_s_emulated,frame_s,load_imbalance_pct,resident_voxels_max,bytes_sent_max"
for ds in hipip skull; do
  for n in 1 2 4 8; do
    maxi=$(python3 -c "import math;print(int(math.log2($n)))")
    for i in $(seq 0 "$maxi"); do
      "$ivr" render --dataset "$ds" --size 1024,1024 --ranks "$n" --interleave "$i" --threads 2 \
        --out "$out/$ds-$n-$i.png" --stats "$out/$ds-$n-$i.json" 2>/dev/null
      python3 - "$out/$ds-$n-$i.json" <<'PY'
import json,sys
s=json.load(open(sys.argv[1]))
print(f"{s['dataset']},{s['ranks']},{s['interleave']},{s['render_s_max']:.4f},{s['composite_s_max']:.4f},{s['gather_s_max']:.4f},{s['frame_s_emulated']:.4f},{s['frame_s']:.4f},{s['load_imbalance_pct']:.1f},{max(s['resident_voxels'])},{max(s['bytes_sent'])}")
PY
    done
  done
done
