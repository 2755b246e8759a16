// shaders/numerics.wgsl: f32 arithmetic helpers: constants, exact sums (two_sum, df_add) and
// `opaque`, the drive angle reduced before sin/cos, sign and finiteness tests, phase fractions.

const PI: f32 = 3.14159265358979;
const TWO_PI: f32 = 6.28318530717959;

/// The sum s an f32 addition gives, and what it lost. `s` passes through `opaque` so that the
/// compiler cannot simplify (s - a) - b to 0 (llvmpipe's NIR does, WGSL has no exact math).
fn two_sum(a: f32, b: f32) -> vec2<f32> {
    let s = opaque(a + b);
    let bb = s - a;
    return vec2<f32>(s, (a - (s - bb)) + (b - bb));
}

/// x, as the compiler must assume it may have changed (an xor with a runtime zero).
fn opaque(x: f32) -> f32 {
    return bitcast<f32>(bitcast<u32>(x) ^ disp.opaque_zero);
}

/// (hi, lo) + x, renormalised.
fn df_add(hi: f32, lo: f32, x: f32) -> vec2<f32> {
    let s = two_sum(hi, x);
    return two_sum(s.x, s.y + lo);
}

/// The drive angle 2 pi f t for the phase ph = f t, reduced to [-pi, pi] before sin/cos.
fn drive_angle(ph: f32) -> f32 {
    return TWO_PI * (ph - round(ph));
}

fn nonfinite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) == 0x7f800000u;
}

fn sgn(x: f32) -> f32 {
    return select(-1.0, 1.0, x > 0.0);
}

fn half_range(lo: f32, hi: f32) -> f32 {
    return 0.5 * (hi - lo);
}

/// How far (in cycles, in (0, 1]) the phase fraction `off` (modulo 1) lies ahead of fa.
fn next_phase(fa: f32, off: f32) -> f32 {
    let d = off - fa;
    let r = d - floor(d);
    return select(r, 1.0, r <= 0.0);
}

/// Whether the cycle fraction `off` (taken modulo 1) falls in (fa, fb], 0 <= fa < fb <= 1.
fn contains_phase(fa: f32, fb: f32, off: f32) -> bool {
    let o = off - floor(off);
    return (o > fa && o <= fb) || (o + 1.0 > fa && o + 1.0 <= fb);
}
