#!/bin/sh
# Two ivr binaries side by side on the re-balancing table (#14): for each
# dataset, scripts/rebalance_table.sh with binary A and then with B (so
# the machine's drift falls on both about alike), each line prefixed
# with the binary's name. For a before/after figure build the old commit
# in a worktree (see scripts/compare_builds.sh).
#
#   scripts/rebalance_pair.sh A B [F] [S] [DATASETS] [RANKS] [MODES]
#   e.g. scripts/rebalance_pair.sh /tmp/old/target/release/ivr target/release/ivr 48 16 "skull hipip shockwave head" 8 "off work"
set -eu
A=$1; B=$2; F=${3:-48}; S=${4:-16}
DATASETS=${5:-skull hipip shockwave head}
RANKS=${6:-8}
MODES=${7:-off work}
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=$(mktemp)
trap 'rm -f "$OUT"' EXIT
first=1
for d in $DATASETS; do
  for b in "$A" "$B"; do
    IVR=$b "$HERE/rebalance_table.sh" "$F" "$S" "$d" "$RANKS" "$MODES" >"$OUT"
    if [ $first = 1 ]; then
      head -1 "$OUT"
      sed -n 2p "$OUT" | sed 's/^/binary,/'
      first=0
    fi
    tail -n +3 "$OUT" | sed "s|^|$b,|"
  done
done
