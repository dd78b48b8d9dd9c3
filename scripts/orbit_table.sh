#!/bin/sh
# Many frames per run (#10): an orbit of K views with the data loaded
# once; prints, per (N, i), the wall time of the frames (after loading),
# the sum of the frames' own frame_s (stats lines), their ratio (the
# per-frame overhead: PNG writing, stats, the loop) and frames/s.
#
#   scripts/orbit_table.sh [K] [SIZE] [DATASET]      (default 120 512 skull)
set -eu
K=${1:-120}
SIZE=${2:-512}
DS=${3:-skull}
IVR=${IVR:-$(cd "$(dirname "$0")/.." && pwd)/target/release/ivr}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); $DS ${SIZE}², orbit of $K frames, in process"
echo "N,i,frames wall s,sum of frame_s,wall / sum,frames/s,load s"
for cfg in "8 0" "8 3"; do
  set -- $cfg
  "$IVR" render --dataset "$DS" --ranks "$1" --interleave "$2" --size "$SIZE,$SIZE" --orbit "$K" \
    --out "$T/f%04d.png" --stats "$T/s.jsonl" 2>"$T/err"
  python3 - "$T" "$1" "$2" <<'PY'
import json, re, sys
t, n, i = sys.argv[1:]
lines = [json.loads(l) for l in open(f"{t}/s.jsonl")]
msg = open(f"{t}/err").read()
wall = float(re.search(r"frames in ([0-9.]+) s", msg).group(1))
load = float(re.search(r", ([0-9.]+) s of loading", msg).group(1))
s = sum(l["frame_s"] for l in lines)
print(f"{n},{i},{wall:.3f},{s:.3f},{wall / s:.3f},{len(lines) / wall:.1f},{load:.3f}")
PY
done
