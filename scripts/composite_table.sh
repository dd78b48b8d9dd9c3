#!/bin/sh
# Compositing of real frames, an earlier ivr beside this one, same machine,
# same session: the skull at 1024², i = 0, N = 8 and 64 in process and N = 8
# under mpirun; composite + convert + gather of the slowest rank (median of
# R single-frame runs), peak RSS of the in-process job, and a memcpy of
# the bytes a dense f32 binary swap moves (from `ivr bench composite`).
#
#   scripts/composite_table.sh BEFORE_IVR [R]      (both built with --features mpi)
set -eu
BEFORE=$1
R=${2:-5}
AFTER=${AFTER:-$(cd "$(dirname "$0")/.." && pwd)/target/release/ivr}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
med() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
comm_ms() {
  python3 -c "
import json,sys;d=json.load(open(sys.argv[1]))
print(round(1000*max(a+b+c for a,b,c in zip(d['composite_s'],d['convert_s'],d['gather_s'])),1))" "$1"
}
row() { # label exe n backend extra-args...
  label=$1; exe=$2; n=$3; be=$4; shift 4
  v=""; rss=""
  for k in $(seq "$R"); do
    if [ "$be" = mpi ]; then
      mpirun --oversubscribe -np "$n" "$exe" render --dataset skull --size 1024,1024 --threads 1 \
        --out "$T/o.png" --stats "$T/s.json" "$@" >/dev/null 2>&1
    else
      /usr/bin/time -f %M -o "$T/rss" "$exe" render --dataset skull --ranks "$n" --size 1024,1024 \
        --out "$T/o.png" --stats "$T/s.json" "$@" >/dev/null 2>&1
      rss="$rss $(cat "$T/rss")"
    fi
    v="$v $(comm_ms "$T/s.json")"
  done
  r=$(for x in $rss; do echo "$x"; done | med)
  echo "$label,$n,$be,$(for x in $v; do echo "$x"; done | med),${r:+$((r / 1024))}"
}
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); skull 1024², i = 0; median of $R runs"
echo "version,N,backend,composite+convert+gather ms,peak RSS MB"
for n in 8 64; do
  row before "$BEFORE" $n local
  for c in binary-swap radix-k direct-send; do row "now $c" "$AFTER" $n local --compositor $c; done
done
row before "$BEFORE" 8 mpi
for c in binary-swap radix-k direct-send; do
  for p in f32 u8; do row "now $c $p" "$AFTER" 8 mpi --compositor $c --precision $p; done
done
for n in 8 64; do
  m=$("$AFTER" bench composite --ranks $n --frames 1 | tail -1 | cut -d, -f19)
  echo "memcpy of a dense f32 binary swap's bytes at N = $n: $(python3 -c "print(round(1000*$m,1))") ms"
done
