#!/bin/sh
# Compositing side by side with IceT (the compositor of ParaView and
# VisIt) on this machine: IceT's SimpleTiming test (transparent, binary
# swap and radix-k) and `ivr bench composite` (every strategy, f32 and
# u8), same process count and image size; prints the median over frames
# of each one's composite time (IceT's includes its collect) and bytes.
#
#   scripts/icet_compare.sh [NPROC] [SIZE] [FRAMES]
#
# Needs: an ivr built with --features mpi (cargo build --release
# --features mpi), OpenMPI, cmake, a C compiler, git (IceT is cloned
# into $ICET_DIR, default target/icet, and built without OpenGL once).
set -eu
NP=${1:-8}
SIZE=${2:-1024}
FRAMES=${3:-20}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
ICET_DIR=${ICET_DIR:-$ROOT/target/icet}
IVR=${IVR:-$ROOT/target/release/ivr}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
RUN="mpirun --oversubscribe -np $NP"
if [ ! -x "$ICET_DIR/build/bin/icetTests_mpi" ]; then
  [ -d "$ICET_DIR/src" ] || git clone -q https://github.com/kmorel/IceT.git "$ICET_DIR/src"
  mkdir -p "$ICET_DIR/build"
  (cd "$ICET_DIR/build" &&
    cmake "$ICET_DIR/src" -DICET_USE_OPENGL=OFF -DICET_USE_MPI=ON -DBUILD_TESTING=ON \
      -DCMAKE_BUILD_TYPE=Release >/dev/null &&
    make -j"$(nproc)" icetTests_mpi >/dev/null)
fi
med() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'); $NP processes; ${SIZE}x${SIZE}; $FRAMES frames; medians"
echo "who,strategy,precision,composite_ms,bytes_sent"
for s in bswap radixk; do
  $RUN "$ICET_DIR/build/bin/icetTests_mpi" -width "$SIZE" -height "$SIZE" SimpleTiming \
    -transparent -$s -frames "$FRAMES" 2>/dev/null | grep '^LOG' > /tmp/icet_$$.csv
  # LOG columns: 20 composite time (its collect included), 22 bytes sent.
  echo "icet,$s,f32,$(awk -F, '{print 1000*$20}' /tmp/icet_$$.csv | med),$(awk -F, '{print $22}' /tmp/icet_$$.csv | med)"
done
for c in binary-swap radix-k direct-send; do
  for p in f32 u8; do
    $RUN "$IVR" bench composite --compositor $c --precision $p --size "$SIZE,$SIZE" \
      --frames "$FRAMES" 2>/dev/null | tail -n +2 > /tmp/ivr_$$.csv
    # Columns: 8 frame time (composite + collect, slowest rank), 7 bytes.
    echo "ivr,$c,$p,$(awk -F, '{print 1000*$8}' /tmp/ivr_$$.csv | med),$(awk -F, '{print $7}' /tmp/ivr_$$.csv | med)"
  done
done
rm -f /tmp/icet_$$.csv /tmp/ivr_$$.csv
