#!/usr/bin/env bash
# The MPI tests against MPICH (issue #15): builds ivr with --features mpi
# linked with MPICH (rsmpi's build probe takes the compiler wrapper named
# by MPICC) into its own target directory, and runs tests/mpi.rs with
# MPICH's launcher (IVR_TEST_MPIRUN). OpenMPI stays the system default;
# both are installed side by side on Debian (`apt-get install -y
# libmpich-dev mpich`: mpicc.mpich, mpirun.mpich).
#
#   scripts/test_mpich.sh            # build and test
#   scripts/test_mpich.sh --build    # build only (target/mpich/release/ivr)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v mpicc.mpich >/dev/null && command -v mpirun.mpich >/dev/null || {
  echo "test_mpich.sh: needs MPICH: apt-get install -y libmpich-dev mpich" >&2
  exit 2
}
export MPICC=mpicc.mpich CARGO_TARGET_DIR=target/mpich IVR_TEST_MPIRUN=mpirun.mpich
if [ "${1:-}" = --build ]; then
  cargo build --release --features mpi
else
  cargo test --release --features mpi --test mpi
fi
