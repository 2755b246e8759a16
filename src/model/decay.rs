//! The slowest free decay of an instance's machine (and magnet): the time constant that says
//! how long its start-up transient takes to die out, for `validate`'s settling warning.

use nalgebra::{Matrix2, Matrix4};

use super::{Drive, Instance, Machine};

/// Decay rates below this (1/s) are modes that never decay (a free rigid-body translation of a
/// two_mass machine without suspension: never excited from rest, so not a transient).
const NO_MODE: f64 = 1e-12;

/// Iterations of the Schur decomposition of a two_mass machine's 4x4 system before giving up
/// (a few dozen suffice for any physical machine).
const SCHUR_ITERATIONS: usize = 1000;

impl Instance {
    /// Time constant of the slowest-decaying free mode, s: the largest `1/sigma` over the
    /// machine's modes (`sigma = zeta omega_n` for an underdamped mode, the slow root for an
    /// overdamped one) with the material's mass on the tray (it moves with the tray while it
    /// sticks, the slowest case), and the magnet's flux (`1/(c0 delta)`). `None` for a kinematic
    /// tray with a force drive (nothing rings); infinite for an undamped machine.
    pub fn slowest_time_constant(&self) -> Option<f64> {
        let m_t = self.material.map_or(0.0, |m| m.m_t);
        let machine = match self.machine {
            Machine::Kinematic { .. } => None,
            Machine::OneMass { m, x, y } => {
                let slow = |s: super::Suspension| sigma_1dof(m + m_t, s.n, s.c_pos.min(s.c_neg));
                Some(slow(x).min(slow(y)))
            }
            Machine::TwoMass {
                m1,
                m2,
                c,
                n,
                c1,
                n1,
                c2,
                n2,
            } => {
                let minv = Matrix2::new(1.0 / (m1 + m_t), 0.0, 0.0, 1.0 / m2);
                let k = minv * Matrix2::new(c + c1, -c, -c, c + c2);
                let d = minv * Matrix2::new(n + n1, -n, -n, n + n2);
                #[rustfmt::skip]
                let a = Matrix4::new(
                    0.0, 0.0, 1.0, 0.0,
                    0.0, 0.0, 0.0, 1.0,
                    -k[(0, 0)], -k[(0, 1)], -d[(0, 0)], -d[(0, 1)],
                    -k[(1, 0)], -k[(1, 1)], -d[(1, 0)], -d[(1, 1)],
                );
                // Bounded iterations: a matrix of extreme (or non-finite) entries may never
                // converge; then there is no estimate (and no settling warning).
                nalgebra::linalg::Schur::try_new(a, f64::EPSILON, SCHUR_ITERATIONS).map(|schur| {
                    let sigma = schur
                        .complex_eigenvalues()
                        .iter()
                        .filter(|l| l.norm() > NO_MODE)
                        .map(|l| -l.re)
                        .fold(f64::INFINITY, f64::min);
                    sigma.max(0.0)
                })
            }
        };
        let magnet = match self.drive {
            Drive::Electromagnetic { c0, delta, .. } => Some(c0 * delta),
            _ => None,
        };
        let sigma = [machine, magnet].into_iter().flatten().reduce(f64::min)?;
        Some(if sigma > 0.0 {
            1.0 / sigma
        } else {
            f64::INFINITY
        })
    }
}

/// Decay rate of `M q'' + n q' + c q = 0`: `n/(2M)` underdamped, the slow root overdamped,
/// `n/M` without a spring (the velocity decays; the position is free).
fn sigma_1dof(mass: f64, n: f64, c: f64) -> f64 {
    if c <= 0.0 {
        return n / mass;
    }
    let disc = n * n - 4.0 * mass * c;
    if disc <= 0.0 {
        n / (2.0 * mass)
    } else {
        (n - disc.sqrt()) / (2.0 * mass)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_dof_rates() {
        // zeta omega_n for an underdamped oscillator: m = 1, omega_n = 100, zeta = 0.03.
        let (m, w, z) = (1.0, 100.0, 0.03);
        assert!((sigma_1dof(m, 2.0 * z * w * m, m * w * w) - z * w).abs() < 1e-12);
        // Overdamped: the slow root omega_n (zeta - sqrt(zeta^2 - 1)).
        let z = 2.0;
        let want = w * (z - (z * z - 1.0f64).sqrt());
        assert!((sigma_1dof(m, 2.0 * z * w * m, m * w * w) - want).abs() < 1e-9);
        assert_eq!(sigma_1dof(2.0, 4.0, 0.0), 2.0);
    }
}
