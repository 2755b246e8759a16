#!/bin/sh
# Remakes the figures of docs/paper-figures.md: runs every sweeps/paper/*.toml that declares
# [[plot]] tables (into results/paper/, on the CPU reference), draws the oscillograms the sweep
# files name, and copies every image into docs/images/paper/ (recompressed by optipng).
# Usage: scripts/paper-figures.sh [path/to/vibrosweep]   (default: cargo run --release)
set -eu
cd "$(dirname "$0")/.."
if [ $# -ge 1 ]; then VS="$1"; else cargo build --release --quiet; VS=target/release/vibrosweep; fi
IMG=docs/images/paper
mkdir -p "$IMG" results/paper
for f in fig05 fig06 fig11 fig13 fig14 fig15 fig19; do
    "$VS" run "sweeps/paper/$f.toml" --backend cpu --force
    cp results/paper/"$f"-*.png "$IMG"/
done
trace() { # SWEEP INSTANCE IMAGE [trace options]
    s=$1 i=$2 out=$3
    shift 3
    "$VS" trace "sweeps/paper/$s.toml" --instance "$i" --force --plot "$IMG/$out" "$@"
}
trace fig02 0 fig02.png
trace fig05 22 fig05-trace.png --cycles 4
for i in 0 1 2; do
    abc=$(echo abc | cut -c$((i + 1)))
    trace fig07 "$i" "fig07$abc.png" --from-cycle 197 --cycles 16
    trace fig08 "$i" "fig08$abc.png" --from-cycle 198 --cycles 16
done
trace fig09 0 fig09-e1.png --from-cycle 0 --cycles 3
trace fig09 1 fig09-e0.9.png --from-cycle 0 --cycles 3
trace fig09 2 fig09-e0.5.png --from-cycle 0 --cycles 3
trace fig10 0 fig10-stiff.png --from-cycle 0 --cycles 2
trace fig10 1 fig10-soft.png --from-cycle 0 --cycles 2
trace fig11 42 fig11a.png --cycles 12
trace fig11 93 fig11b.png --cycles 12
trace fig16-18 0 fig16.png --cycles 3
trace fig16-18 0 fig17.png --cycles 8
trace fig16-18 1 fig18.png --cycles 4
trace fig19 3 fig19-trace.png --cycles 3
# Lossless recompression where optipng is installed (the images stay under 150 KB).
if command -v optipng >/dev/null; then optipng -quiet -o2 "$IMG"/*.png; fi
ls -l "$IMG"
