// shaders/cut_hook.wgsl: test-only. A stand-in for the loop limiter of Mesa 22.3's llvmpipe
// (which ends an invocation's loops after 65,535 iterations in all) on drivers without one:
// every invocation abandons its loops after Dispatch.cut_after units of work (0 = never), so
// that the rerun of a cut chunk is exercised on every adapter (GpuBackend::set_cut_after).
// Joined only into a variant with `cut_hook` (src/gpu/shaders.rs); in every other the
// generated header defines `cut_start` and `cut_reached` as stubs that never cut, so the
// production shader has no such compare.

var<private> cut_at: u32;

/// At the start of an invocation: the work after which it is cut.
fn cut_start() {
    cut_at = select(0xffffffffu, disp.cut_after, disp.cut_after != 0u);
}

/// Whether the invocation has done its work: its loops end as the limiter would end them.
fn cut_reached() -> bool {
    return work >= cut_at;
}
