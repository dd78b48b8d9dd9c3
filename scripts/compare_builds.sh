#!/bin/sh
# Two ivr binaries side by side (#16): the median render_s of ROUNDS runs
# (a number in the stats of binaries before the one-schema commit, a
# one-entry array after: both are read)
# of `--repeat 7` each, A and B alternating so that the machine's drift
# falls on both, on the issue's three scenes, and whether their images are
# the same bytes. For a before/after figure build the old commit in a
# worktree:
#
#   git worktree add /tmp/old <commit> && (cd /tmp/old && cargo build --release)
#   scripts/compare_builds.sh /tmp/old/target/release/ivr target/release/ivr [ISA] [ROUNDS] [EXTRA]
#
# ISA: --isa for both (default avx2-loads); EXTRA: more flags for B only
# (e.g. "--packet 16"). Builds from 803db1d on run 16-ray packets by
# default on AMD CPUs with AVX2 scalar loads, older ones 8: across that
# commit give B "--packet 8" to compare the kernels alone. CLOCK=cpu
# ranks by the workers' CPU clocks (`render_cpu_s`) instead of the wall
# clock: time the VM's host takes from this one then falls on neither
# binary.
set -eu
A=$1; B=$2; ISA=${3:-avx2-loads}; N=${4:-5}; EXTRA=${5:-}
KEY=render_s; [ "${CLOCK:-wall}" = cpu ] && KEY=render_cpu_s
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); A=$A B=$B $EXTRA; --isa $ISA; median of $N of $KEY"
echo "scene,A s,B s,B/A,images"
for sc in "skull 256³ at 1024²|--dataset skull --size 1024,1024 --view 30,20" \
          "hipip 68³ at 512²|--dataset hipip --size 512,512 --view 30,20" \
          "shockwave 128³ at 512²|--dataset shockwave --synth-size 128 --size 512,512 --view 30,20"; do
  label=${sc%%|*}; args=${sc#*|}; ra=""; rb=""
  for _ in $(seq "$N"); do
    # shellcheck disable=SC2086
    "$A" render $args --isa "$ISA" --repeat 7 --out "$tmp/a.png" --stats "$tmp/a.json" 2>/dev/null
    ra="$ra $(python3 -c "import json,sys;r=json.load(open(sys.argv[1]))[sys.argv[2]];print(r[0] if isinstance(r,list) else r)" "$tmp/a.json" "$KEY")"
    # shellcheck disable=SC2086
    "$B" render $args --isa "$ISA" $EXTRA --repeat 7 --out "$tmp/b.png" --stats "$tmp/b.json" 2>/dev/null
    rb="$rb $(python3 -c "import json,sys;r=json.load(open(sys.argv[1]))[sys.argv[2]];print(r[0] if isinstance(r,list) else r)" "$tmp/b.json" "$KEY")"
  done
  same=$(cmp -s "$tmp/a.png" "$tmp/b.png" && echo same || echo differ)
  python3 - "$label" "$ra" "$rb" "$same" <<'PY'
import statistics as st, sys
label, ra, rb, same = sys.argv[1:]
a = st.median(float(x) for x in ra.split()); b = st.median(float(x) for x in rb.split())
print(f"{label},{a:.4f},{b:.4f},{b / a:.3f},{same}")
PY
done
