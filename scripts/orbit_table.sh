#!/bin/sh
# Many frames per run (#10): an orbit of K views with the data loaded
# once, with and without overlap, in process and under mpirun. Prints, per
# (backend, N, i, overlap): the wall time of the frames (after loading),
# the sum of the frames' own frame_s (stats lines; with overlap a frame's
# frame_s is its latency, render start to rearrange end, so the sum counts
# the overlapped time twice), wall / sum, frames/s, and the steady state
# the run reported (seconds per frame; render and composite + convert +
# gather medians).
#
#   scripts/orbit_table.sh [K] [SIZE] [DATASET] [MPI_NP]   (default 120 512 skull 4)
set -eu
K=${1:-120}
SIZE=${2:-512}
DS=${3:-skull}
NP=${4:-4}
IVR=${IVR:-$(cd "$(dirname "$0")/.." && pwd)/target/release/ivr}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); $DS ${SIZE}², orbit of $K frames"
echo "backend,N,i,overlap,frames wall s,sum of frame_s,wall / sum,frames/s,steady s/frame,render s,composite+gather s,load s"
row() { # backend N i overlap, then the command
  b=$1 n=$2 i=$3 ov=$4
  shift 4
  "$@" --dataset "$DS" --interleave "$i" --size "$SIZE,$SIZE" --orbit "$K" --overlap "$ov" \
    --out "$T/f%04d.png" --stats "$T/s.jsonl" 2>"$T/err"
  python3 - "$T" "$b" "$n" "$i" "$ov" <<'PY'
import json, re, sys
t, b, n, i, ov = sys.argv[1:]
lines = [json.loads(l) for l in open(f"{t}/s.jsonl")]
msg = open(f"{t}/err").read()
wall = float(re.search(r"frames in ([0-9.]+) s", msg).group(1))
load = float(re.search(r", ([0-9.]+) s of loading", msg).group(1))
st = re.search(r"steady state ([0-9.]+) s per frame.*?render [^0-9]*([0-9.]+) s, composite \+ convert \+ gather max(?: \+ rearrange)? ([0-9.]+) s", msg)
s = sum(l["frame_s"] for l in lines)
print(f"{b},{n},{i},{ov},{wall:.3f},{s:.3f},{wall / s:.3f},{len(lines) / wall:.2f},{st.group(1)},{st.group(2)},{st.group(3)},{load:.3f}")
PY
}
for cfg in "8 0" "8 3"; do
  set -- $cfg
  for ov in off on; do
    row local "$1" "$2" "$ov" "$IVR" render --ranks "$1"
  done
done
if command -v mpirun >/dev/null 2>&1; then
  # i = 0 and the largest i the world allows (2 for 4 ranks).
  IMAX=$(python3 -c "import sys; n=int(sys.argv[1]); print((n & -n).bit_length() - 1)" "$NP")
  for i in 0 "$IMAX"; do
    for ov in off on; do
      row mpi "$NP" "$i" "$ov" mpirun --oversubscribe -np "$NP" "$IVR" render --threads 1
    done
  done
fi
