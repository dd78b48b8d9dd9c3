#!/bin/sh
# The SIMD paths of one binary side by side (#16): `--isa portable`
# (wide as the build targets it), `avx2-gathers`, `avx2-loads` (AVX2 + FMA
# chosen at run time) and `best` (what this CPU gets by default), on the
# issue's scenes, shading on. Prints the median frame time of R frames,
# Msamples/s and the cost per evaluated sample per core, in ns and in
# cycles at the clock /proc/cpuinfo reports. Each runs its built-in packet
# width (`Packet::builtin`: 16 rays for AVX2 scalar loads on AMD, else 8),
# which the "path run" column names.
#
#   scripts/isa_table.sh [R] [THREADS]      (default 5, all cores)
set -eu
R=${1:-5}
T=${2:-$(nproc)}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
IVR=${IVR:-$ROOT/target/release/ivr}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
MHZ=$(awk -F: '/cpu MHz/ {s += $2; n++} END {printf "%.0f", s / n}' /proc/cpuinfo)
echo "cpu: $(lscpu | grep 'Model name' | sed 's/.*: *//'), ${MHZ} MHz, $T threads; $("$IVR" --version)"
echo "scene,isa,path run,frame s,Msamples/s,ns per evaluated sample per core,cycles per evaluated sample per core"
for sc in "skull 256³ at 1024²|--dataset skull --size 1024,1024 --view 30,20" \
          "hipip 68³ at 512²|--dataset hipip --size 512,512 --view 30,20" \
          "shockwave 128³ at 512²|--dataset shockwave --synth-size 128 --size 512,512 --view 30,20"; do
  label=${sc%%|*}; args=${sc#*|}
  for isa in portable avx2-gathers avx2-loads best; do
    # shellcheck disable=SC2086
    if ! "$IVR" render $args --isa "$isa" --threads "$T" --repeat "$R" --out "$tmp/o.png" \
        --stats "$tmp/s.json" 2>"$tmp/err"; then
      echo "$label,$isa,$(tail -1 "$tmp/err")"
      continue
    fi
    python3 - "$tmp/s.json" "$label" "$isa" "$T" "$MHZ" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
label, isa, t, mhz = sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
ns = s["render_s_max"] * t * 1e9 / max(s["samples_evaluated"], 1)
print(f"{label},{isa},{s['gathers']} ({s['packet']} rays),{s['render_s_max']:.3f},{s['msamples_per_s']:.1f},{ns:.2f},{ns * mhz / 1e3:.1f}")
PY
  done
done
