#!/bin/sh
# The cost split's time (`split_s`: probe and plane search, #14) of two
# ivr binaries in turn, R rounds, in process, 1024², `--balance cost`;
# per scene the median of each, their ratio and whether the last images
# of the two were the same bytes.
#
#   scripts/split_pair.sh OLD NEW R "SCENE FLAGS" ...
#   e.g. scripts/split_pair.sh /tmp/ivr_old target/release/ivr 5 "--dataset skull --ranks 8"
set -eu
[ $# -ge 4 ] || { echo "usage: $0 OLD NEW R \"SCENE FLAGS\" ..." >&2; exit 2; }
OLD=$1; NEW=$2; R=$3; shift 3
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'), family $(grep -m1 'cpu family' /proc/cpuinfo | sed 's/.*: //') model $(grep -m1 '^model' /proc/cpuinfo | sed 's/.*: //'), $(nproc) vCPUs; in process, 1024², --balance cost; median of $R rounds in turn"
echo "scene,old split_s,new split_s,old/new,same image"
for sc in "$@"; do
  for k in $(seq "$R"); do
    for b in old new; do
      if [ $b = old ]; then IVR=$OLD; else IVR=$NEW; fi
      # A failed render stops the script with its message.
      # shellcheck disable=SC2086 # the scene's flags split on purpose
      if ! "$IVR" render $sc --size 1024,1024 --balance cost --out "$T/$b.png" --stats "$T/$b$k.json" >/dev/null 2>"$T/err"; then
        cat "$T/err" >&2
        exit 1
      fi
    done
  done
  python3 - "$sc" "$R" "$T" <<'PY'
import json, sys, statistics as st, filecmp
sc, r, t = sys.argv[1], int(sys.argv[2]), sys.argv[3]
med = lambda b: st.median(json.load(open(f"{t}/{b}{k}.json"))["split_s"] for k in range(1, r + 1))
o, n = med("old"), med("new")
print(f"{sc},{o:.3f},{n:.3f},{o / n:.2f},{filecmp.cmp(f'{t}/old.png', f'{t}/new.png', shallow=False)}")
PY
done
