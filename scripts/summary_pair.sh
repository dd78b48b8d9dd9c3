#!/bin/sh
# What a stored summary saves the cost split (#14, `ivr summarize`):
# `split_s` of `ivr render --balance cost` without and with `--summary`
# in turn, R rounds, in process, 256² (the planes do not depend on the
# image size), per rank count N: the median of each, their ratio, and
# whether every pair of images was the same bytes. First it times `ivr
# summarize` (3 runs) and gives the summary's size.
#
#   scripts/summary_pair.sh R VOLUME X,Y,Z "N ..." [RENDER FLAGS...]
#   e.g. scripts/summary_pair.sh 5 /tmp/big1024.raw 1024,1024,1024 "8 64"
set -eu
[ $# -ge 4 ] || { echo "usage: $0 R VOLUME X,Y,Z \"N ...\" [RENDER FLAGS...]" >&2; exit 2; }
R=$1; VOL=$2; DIMS=$3; RANKS=$4; shift 4
IVR=${IVR:-$(cd "$(dirname "$0")/.." && pwd)/target/release/ivr}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'), family $(grep -m1 'cpu family' /proc/cpuinfo | sed 's/.*: //') model $(grep -m1 '^model' /proc/cpuinfo | sed 's/.*: //'), $(nproc) vCPUs; $VOL $DIMS; extra flags: $*"
for k in 1 2 3; do
  "$IVR" summarize --volume "$VOL" --dims "$DIMS" --out "$T/v.sum"
done
echo "summary bytes: $(stat -c %s "$T/v.sum"); volume bytes: $(stat -c %s "$VOL")"
echo "N,split_s without,split_s with,without/with,same images"
for n in $RANKS; do
  same=yes
  for k in $(seq "$R"); do
    for b in without with; do
      if [ $b = with ]; then S="--summary $T/v.sum"; else S=""; fi
      # shellcheck disable=SC2086 # the flags split on purpose
      "$IVR" render --volume "$VOL" --dims "$DIMS" --ranks "$n" --balance cost $S "$@" \
        --size 256,256 --out "$T/$b.png" --stats "$T/$b$k.json" >/dev/null 2>&1
    done
    cmp -s "$T/without.png" "$T/with.png" || same=no
  done
  python3 - "$n" "$R" "$T" "$same" <<'PY'
import json, sys, statistics as st
n, r, t, same = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
a = st.median(json.load(open(f"{t}/without{k}.json"))["split_s"] for k in range(1, r + 1))
b = st.median(json.load(open(f"{t}/with{k}.json"))["split_s"] for k in range(1, r + 1))
print(f"{n},{a:.3f},{b:.3f},{a / b:.2f},{same}")
PY
done
