#!/bin/sh
# Two ivr binaries in turn (A B A B ...) on in-process ranks (#14, #16):
# per dataset and round, N ranks render one view F times at 1024², and
# each binary's rank mean (the mean over ranks of each rank's median
# render_s over frames 5..F) and rank max are printed, with B/A of the
# round. Alternating within a round keeps the host's drift out of B/A.
#
#   scripts/rank_pair.sh A B [ROUNDS] [DATASETS] [N] [F]
#   e.g. scripts/rank_pair.sh /tmp/old/target/release/ivr target/release/ivr 4 "skull shockwave hipip" 8 12
set -eu
A=$1; B=$2; R=${3:-4}; DATASETS=${4:-skull shockwave hipip}; N=${5:-8}; F=${6:-12}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
for k in $(seq "$F"); do echo "30,20"; done >"$T/v.txt"
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); in process, N = $N, i = 0, 1024², view 30,20 $F times; A=$A B=$B"
echo "dataset,round,A rank mean ms,B rank mean ms,B/A mean,A rank max ms,B rank max ms,B/A max"
for d in $DATASETS; do
  for r in $(seq "$R"); do
    for b in A B; do
      if [ $b = A ]; then bin=$A; else bin=$B; fi
      "$bin" render --dataset "$d" --ranks "$N" --size 1024,1024 --views "$T/v.txt" \
        --out "$T/%03d.png" --stats "$T/$b.jsonl" >/dev/null 2>&1
    done
    python3 - "$T/A.jsonl" "$T/B.jsonl" "$d" "$r" <<'PY'
import json, sys, statistics as st
def fig(path):
    rows = [json.loads(l) for l in open(path)][4:]
    n = len(rows[0]["render_s"])
    med = [st.median(x["render_s"][k] for x in rows) for k in range(n)]
    return 1000 * st.mean(med), 1000 * max(med)
(am, ax), (bm, bx) = fig(sys.argv[1]), fig(sys.argv[2])
print(f"{sys.argv[3]},{sys.argv[4]},{am:.1f},{bm:.1f},{bm / am:.3f},{ax:.1f},{bx:.1f},{bx / ax:.3f}")
PY
  done
done
