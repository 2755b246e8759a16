#!/usr/bin/env bash
# A 10-million-instance sweep of short runs, to show that memory stays bounded whatever the
# sweep's size: the grid is never materialised, instances go through the backend in chunks and
# the rows stream to the results file. Prints the peak resident memory from /usr/bin/time -v.
# Not run by CI (it writes about 3 GB of CSV, 1 GB of Parquet); CI runs the same path at a
# small size.
#
#   scripts/ten_million.sh [BACKEND] [OUT_DIR] [FORMAT] [ANGLES]
#   BACKEND: gpu (default), auto or cpu; FORMAT: csv (default) or parquet;
#   ANGLES: vibration angles in the grid, 100 (default: 10^7 instances) or 10 (10^6)
#   VIBROSWEEP_BIN=path: run that binary instead of building the release one
set -euo pipefail
backend=${1:-gpu}
out=${2:-/tmp/vibrosweep-10m}
format=${3:-csv}
angles=${4:-100}
mkdir -p "$out"
cat > "$out/ten_million.toml" <<'TOML'
# 10,000,000 instances: 100 frequencies x 100 amplitudes x 100 angles x 10 frictions,
# 2 settling + 2 measured cycles of 50 steps (200 steps each).
name = "ten_million"
[run]
settle_cycles = 2
measure_cycles = 2
steps_per_cycle = 50
[machine]
kind = "kinematic"
vibration_angle = 30.0
amplitude = 1.0e-3
[drive]
frequency = 50.0
[material]
mass = 1.0
contact = "rigid"
restitution = 0.3
[material.friction]
static = 0.5
sliding = 0.4
[[axis]]
key = "drive.frequency"
linspace = [10.0, 100.0, 100]
[[axis]]
key = "machine.amplitude"
linspace = [0.1e-3, 3.0e-3, 100]
[[axis]]
key = "machine.vibration_angle"
linspace = [5.0, 85.0, ANGLES]
[[axis]]
zip = [
  { key = "material.friction.sliding", linspace = [0.1, 0.55, 10] },
  { key = "material.friction.static", linspace = [0.12, 0.66, 10] },
]
TOML
sed -i "s/ANGLES/$angles/" "$out/ten_million.toml"
# VIBROSWEEP_BIN: a vibrosweep binary already built (default: this checkout's release build).
bin=${VIBROSWEEP_BIN:-}
if [ -z "$bin" ]; then
    cargo build --release --quiet
    bin=./target/release/vibrosweep
fi
/usr/bin/time -v "$bin" run "$out/ten_million.toml" --backend "$backend" \
    --format "$format" --out "$out/ten_million.$format" --force 2> "$out/time.txt" ||
    { cat "$out/time.txt"; exit 1; }
grep -E "vibrosweep:|Maximum resident set size|Elapsed" "$out/time.txt"
echo "rows written: $(sed -n 's/^completed = //p' "$out/ten_million.$format.meta.toml")," \
    "$(stat -c %s "$out/ten_million.$format") bytes"
