#!/usr/bin/env bash
# Run a command on the lavapipe of Debian bookworm-backports (Mesa 25), unpacked into a local
# directory: no root, the system's Mesa untouched.
#
#   scripts/lavapipe25.sh vibrosweep run sweeps/bench.toml --backend gpu
#   scripts/lavapipe25.sh cargo bench --bench gpu_sweep
#
# Why: llvmpipe of Mesa 25 jumps over a branch that no lane of a SIMD group takes, where Mesa
# 22.3 (bookworm's own) runs every branch masked: the integrator runs bench.toml 1.8x faster on
# 25, rows bit-identical (README: Which lavapipe). It compiles each shader variant 4-6x slower
# (once per variant: Mesa caches it on disk).
#
# The packages come through apt-get download (signature-checked, as any apt install) from the
# backports suite of the archive this machine's apt sources already use
# (scripts/backports-source.sh), with apt's lists kept in the local directory.
# VIBROSWEEP_LAVAPIPE_DIR sets that directory (default ~/.cache/vibrosweep/lavapipe25).
# Root may instead install it system-wide, as .ci/run does.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
dir=${VIBROSWEEP_LAVAPIPE_DIR:-$HOME/.cache/vibrosweep/lavapipe25}
lib=$dir/root/usr/lib/x86_64-linux-gnu
if [ "$#" -eq 0 ]; then
    echo "usage: $0 COMMAND [ARGS...]" >&2
    exit 2
fi
if [ ! -f "$dir/lvp_icd.json" ]; then
    [ "$(uname -m)" = x86_64 ] || { echo "$0: x86_64 only" >&2; exit 1; }
    mkdir -p "$dir/lists/partial" "$dir/cache/archives/partial" "$dir/debs"
    "$here/backports-source.sh" > "$dir/backports.sources"
    apt=(-o Dir::Etc::SourceList=/dev/null -o Dir::Etc::SourceParts="$dir/parts"
        -o Dir::State::Lists="$dir/lists" -o Dir::Cache="$dir/cache" -o Debug::NoLocking=1)
    mkdir -p "$dir/parts" && mv "$dir/backports.sources" "$dir/parts/"
    echo "$0: fetching lavapipe from bookworm-backports into $dir" >&2
    apt-get "${apt[@]}" update -qq
    # Mesa 25's Vulkan drivers need a newer libdrm than bookworm's; both come from backports.
    (cd "$dir/debs" && apt-get "${apt[@]}" download mesa-vulkan-drivers libdrm2 libdrm-amdgpu1)
    for deb in "$dir"/debs/*.deb; do
        dpkg-deb -x "$deb" "$dir/root"
    done
    rm -rf "$dir/debs"
    [ -f "$lib/libvulkan_lvp.so" ] || { echo "$0: no libvulkan_lvp.so unpacked" >&2; exit 1; }
    cat > "$dir/lvp_icd.json" <<JSON
{ "file_format_version": "1.0.0",
  "ICD": { "library_path": "$lib/libvulkan_lvp.so", "api_version": "1.4.305" } }
JSON
fi
export VK_ICD_FILENAMES=$dir/lvp_icd.json
export LD_LIBRARY_PATH=$lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
exec "$@"
