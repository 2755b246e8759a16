#!/usr/bin/env python3
"""Issue 3's CPU yardstick: a hand-written, two-thread, JIT-compiled loop over the bench
sweep's equations (a numba `prange` kernel, one instance per iteration), in f64 and in f32.

The issue sets the f64 CPU reference's target at half of this loop in f64 and the GPU
backend's at twice it in f32 (6.6e7 and 1.05e8 instance-steps/s on the machine it was measured
on). The VM's speed varies between sessions, so run this in the same minutes as
`cargo bench --bench cpu_reference` to read the targets against today's machine.
benches/naive_cpu.rs is the same loop in Rust, under criterion.

The equations are those of benches/naive_rk4.wgsl: a lump on a horizontal kinematic tray,
compliant contact, Coulomb friction regularised over V_EPS, fixed-step RK4, four force
evaluations per step, no events, speed only. It is a yardstick, not a model.

Not part of CI (numba is not a dependency of the crate):
    python3 -m venv /tmp/nb && /tmp/nb/bin/pip install numba
    /tmp/nb/bin/python scripts/naive_numba.py            # the 512-instance sample of cpu_reference
    /tmp/nb/bin/python scripts/naive_numba.py --all      # all 8,192 instances
    /tmp/nb/bin/python scripts/naive_numba.py --fastmath # numba's fastmath=True as well
    /tmp/nb/bin/python scripts/naive_numba.py --rotation # the sine by a rotation recurrence too

How such a loop computes the drive's sine moves its speed by 2x and more (libm per stage, or
a recurrence; fastmath or not), and the issue does not say which it measured: read the
reference against the whole range (docs/performance.md).
"""

import argparse
import math
import pathlib
import time
import tomllib

import numba as nb
import numpy as np

G = 9.81
M = 1.0
C = 39478417.6  # (2 pi 1000)^2 N/m
D = 2708.0  # 2 zeta sqrt(c m), zeta = 0.2155
V_EPS = 1e-3


def make(real, fastmath, rotation):
    """The kernel in floating type `real` (np.float64 or np.float32); the drive's sine per
    stage from libm, or (`rotation`) by a rotation recurrence over half steps."""
    g, m, c, d, ve = (real(x) for x in (G, M, C, D, V_EPS))
    zero, half, one, two, six = (real(x) for x in (0.0, 0.5, 1.0, 2.0, 6.0))

    @nb.njit(inline="always", fastmath=fastmath)
    def rhs(r, rv, uv, sn, w2, ax, ay, fs):
        # (r'', u'') of the gap r (r < 0: pressed) and the position along the tray u.
        n = zero
        if r < zero:
            n = max(zero, -c * r - d * rv)
        slip = min(max(uv / ve, -one), one)
        return n / m - g + ay * w2 * sn, -fs * n * slip / m + ax * w2 * sn

    @nb.njit(parallel=True, fastmath=fastmath)
    def run(drive, dt, settle, total, out):
        for i in nb.prange(drive.shape[0]):
            w, ax, ay, fs = drive[i, 0], drive[i, 1], drive[i, 2], drive[i, 3]
            w2 = w * w
            h = real(dt)
            hh = half * h
            da = real(drive[i, 0] * dt)
            r = zero
            rv = zero
            u = zero
            uv = zero
            u0 = zero
            # The half step's rotation (sine and cosine), for the recurrence.
            rc = real(math.cos(0.5 * drive[i, 0] * dt))
            rs = real(math.sin(0.5 * drive[i, 0] * dt))
            sn = zero
            cs = one
            for k in range(total):
                if k == settle:
                    u0 = u
                # Each step's phase from its index (never accumulated).
                a = da * real(k)
                if not rotation:
                    sn = math.sin(a)
                a1, b1 = rhs(r, rv, uv, sn, w2, ax, ay, fs)
                r2, rv2, u2, uv2 = r + hh * rv, rv + hh * a1, u + hh * uv, uv + hh * b1
                if rotation:
                    sn, cs = sn * rc + cs * rs, cs * rc - sn * rs
                else:
                    sn = math.sin(a + half * da)
                a2, b2 = rhs(r2, rv2, uv2, sn, w2, ax, ay, fs)
                r3, rv3, u3, uv3 = r + hh * rv2, rv + hh * a2, u + hh * uv2, uv + hh * b2
                a3, b3 = rhs(r3, rv3, uv3, sn, w2, ax, ay, fs)
                r4, rv4, u4, uv4 = r + h * rv3, rv + h * a3, u + h * uv3, uv + h * b3
                if rotation:
                    sn, cs = sn * rc + cs * rs, cs * rc - sn * rs
                else:
                    sn = math.sin(a + da)
                a4, b4 = rhs(r4, rv4, uv4, sn, w2, ax, ay, fs)
                s6 = h / six
                r = r + s6 * (rv + two * rv2 + two * rv3 + rv4)
                rv = rv + s6 * (a1 + two * a2 + two * a3 + a4)
                u = u + s6 * (uv + two * uv2 + two * uv3 + uv4)
                uv = uv + s6 * (b1 + two * b2 + two * b3 + b4)
            out[i] = (u - u0) / ((total - settle) * dt)

    return run


def axis_values(spec):
    lo, hi, n = spec["linspace"]
    return np.linspace(lo, hi, int(n))


def bench_grid(path):
    """(omega, A cos beta, A sin beta, f_s) per instance of sweeps/bench.toml, in the crate's
    numbering (the last axis fastest; bench.toml has one initial state)."""
    sweep = tomllib.loads(path.read_text())
    axes = []
    for ax in sweep["axis"]:
        if "zip" in ax:
            axes.append(("material.friction.sliding", axis_values(ax["zip"][0])))
        else:
            axes.append((ax["key"], axis_values(ax)))
    keys = [k for k, _ in axes]
    assert keys == [
        "material.friction.sliding",
        "drive.frequency",
        "machine.amplitude",
        "machine.vibration_angle",
    ], keys
    rows = []
    for fs in axes[0][1]:
        for f in axes[1][1]:
            for amp in axes[2][1]:
                for beta in axes[3][1]:
                    b = math.radians(beta)
                    rows.append((2 * math.pi * f, amp * math.cos(b), amp * math.sin(b), fs))
    t = sweep["run"]
    dt = t["dt"]
    return np.array(rows), dt, round(t["settle_time"] / dt), round((t["settle_time"] + t["measure_time"]) / dt)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--all", action="store_true", help="all 8,192 instances, not the 512-instance sample")
    ap.add_argument("--fastmath", action="store_true", help="also run with numba's fastmath=True")
    ap.add_argument(
        "--rotation",
        action="store_true",
        help="also run with the drive's sine by a rotation recurrence instead of libm per stage",
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    nb.set_num_threads(args.threads)
    root = pathlib.Path(__file__).resolve().parent.parent
    drive, dt, settle, total = bench_grid(root / "sweeps" / "bench.toml")
    n = len(drive)
    if not args.all:
        # The sample of benches/cpu_reference.rs: the same multiplicative hash.
        drive = drive[[(k * 2_654_435_761) % n for k in range(512)]]
    variants = [
        (fastmath, rotation)
        for rotation in ([False, True] if args.rotation else [False])
        for fastmath in ([False, True] if args.fastmath else [False])
    ]
    for fastmath, rotation in variants:
        for real in (np.float64, np.float32):
            run = make(real, fastmath, rotation)
            d = np.ascontiguousarray(drive.astype(real))
            out = np.zeros(len(d))
            run(d, dt, settle, total, out)  # compiles
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                run(d, dt, settle, total, out)
                times.append(time.perf_counter() - t0)
            best = min(times)
            print(
                f"{np.dtype(real).name}{' fastmath' if fastmath else ''}"
                f"{' rotation' if rotation else ' sin'}: {len(d)} instances x {total} steps, "
                f"{args.threads} threads: best {best:.3f} s = {len(d) * total / best:.3e} instance-steps/s "
                f"(runs {', '.join(f'{t:.3f}' for t in times)} s; mean speed {out.mean():.4e} m/s)"
            )


if __name__ == "__main__":
    main()
