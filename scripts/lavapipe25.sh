#!/usr/bin/env bash
# Run a command on the newer lavapipe of Debian bookworm-backports (Mesa 25.0), unpacked into a
# local directory: no root, the system's Mesa untouched.
#
#   scripts/lavapipe25.sh vibrosweep run sweeps/bench.toml --backend gpu
#   scripts/lavapipe25.sh cargo bench --bench gpu_sweep
#
# Why: llvmpipe of Mesa 25 jumps over a branch that no lane of a SIMD group takes, where Mesa
# 22.3 (bookworm's own) runs every branch masked. The integrator's rows are bit-identical on
# both; long runs are faster on 25 (bench.toml 1.5x), but it compiles each shader variant 4-6x
# slower (10-40 s instead of 2-6 s, once per variant: Mesa caches it on disk), so short runs and
# the test suite are faster on 22.3. See README.md (Which backend) and docs/performance.md.
#
# VIBROSWEEP_LAVAPIPE_DIR sets where it is unpacked (default ~/.cache/vibrosweep/lavapipe25).
# Root may instead install it system-wide: add "deb http://deb.debian.org/debian
# bookworm-backports main" to the apt sources, then apt-get install -t bookworm-backports
# mesa-vulkan-drivers.
set -euo pipefail
dir=${VIBROSWEEP_LAVAPIPE_DIR:-$HOME/.cache/vibrosweep/lavapipe25}
mirror=http://deb.debian.org/debian
lib=$dir/root/usr/lib/x86_64-linux-gnu
if [ "$#" -eq 0 ]; then
    echo "usage: $0 COMMAND [ARGS...]" >&2
    exit 2
fi
if [ ! -f "$dir/lvp_icd.json" ]; then
    [ "$(uname -m)" = x86_64 ] || { echo "$0: x86_64 only" >&2; exit 1; }
    mkdir -p "$dir"
    echo "$0: fetching lavapipe from bookworm-backports into $dir" >&2
    curl -fsS "$mirror/dists/bookworm-backports/main/binary-amd64/Packages.xz" \
        | xz -dc > "$dir/Packages"
    # Mesa 25's Vulkan drivers need a newer libdrm than bookworm's; both come from backports.
    for pkg in mesa-vulkan-drivers libdrm2 libdrm-amdgpu1; do
        file=$(awk -v p="$pkg" '
            $1 == "Package:" { hit = ($2 == p) }
            hit && $1 == "Filename:" && !done { print $2; done = 1 }' "$dir/Packages")
        [ -n "$file" ] || { echo "$0: $pkg not found in bookworm-backports" >&2; exit 1; }
        curl -fsS "$mirror/$file" -o "$dir/$pkg.deb"
        dpkg-deb -x "$dir/$pkg.deb" "$dir/root"
        rm -f "$dir/$pkg.deb"
    done
    [ -f "$lib/libvulkan_lvp.so" ] || { echo "$0: no libvulkan_lvp.so unpacked" >&2; exit 1; }
    cat > "$dir/lvp_icd.json" <<JSON
{ "file_format_version": "1.0.0",
  "ICD": { "library_path": "$lib/libvulkan_lvp.so", "api_version": "1.4.305" } }
JSON
fi
export VK_ICD_FILENAMES=$dir/lvp_icd.json
export LD_LIBRARY_PATH=$lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
exec "$@"
