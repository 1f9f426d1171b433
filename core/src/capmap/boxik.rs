//! Damped least squares towards a *bin* rather than a pose: the residual is the pose's distance to
//! the bin's box (position per axis beyond a fraction of the half voxel, approach direction beyond
//! a fraction of the direction cell's inscribed radius, roll beyond a fraction of the half roll
//! bin), so any pose inside the bin is a solution. Used by the completion phase of a build (to
//! reach bins next to reached ones) and by the precision check (IK into a bin). Fixed-size
//! arithmetic: no allocation per step.

use super::grid::{Bin, Grid};
use crate::kinematics::{jacobian, ArmChain, ArmScratch, Frame};
use nalgebra::{Matrix3, Matrix6xX, Rotation3, Vector3};

/// Largest arm handled by [`BoxTarget::step`].
pub(crate) const MAX_DOF: usize = 12;

/// A bin as an IK target: its centre and half-widths (already scaled by the aim fraction).
#[derive(Debug, Clone, Copy)]
pub(crate) struct BoxTarget {
    p: Vector3<f64>,
    r: Matrix3<f64>,
    d: Vector3<f64>,
    pos: f64,
    dir: f64,
    roll: f64,
    /// Orientation weight (m/rad).
    pub(crate) w: f64,
}

#[inline]
fn shrink(x: f64, h: f64) -> f64 {
    if x > h {
        x - h
    } else if x < -h {
        x + h
    } else {
        0.0
    }
}

impl BoxTarget {
    /// The box of bin `b` of `grid`, its half-widths times `aim` (< 1 aims inside the bin);
    /// `dir_half` is the direction cell's inscribed radius (rad).
    pub(crate) fn new(grid: &Grid, b: Bin, dir_half: f64, aim: f64) -> BoxTarget {
        let r = grid.orientation_matrix(b.orientation);
        let (pos, roll) = grid.half_widths();
        BoxTarget {
            p: grid.voxel_center(b.voxel),
            d: r.column(0).into(),
            r,
            pos: pos * aim,
            dir: dir_half * aim,
            roll: roll * aim,
            w: pos / roll.min(dir_half),
        }
    }

    /// Weighted dead-zone residual of pose `f`: zero inside the (scaled) box.
    #[inline]
    pub(crate) fn residual(&self, f: &Frame) -> [f64; 6] {
        let dp = self.p - f.p;
        let rerr = log_map(&(self.r * f.r.transpose()));
        let along = rerr.dot(&self.d);
        let perp = rerr - self.d * along;
        let pn = perp.norm();
        let perp = if pn > self.dir {
            perp * ((pn - self.dir) / pn)
        } else {
            Vector3::zeros()
        };
        let rot = perp + self.d * shrink(along, self.roll);
        [
            shrink(dp.x, self.pos),
            shrink(dp.y, self.pos),
            shrink(dp.z, self.pos),
            self.w * rot.x,
            self.w * rot.y,
            self.w * rot.z,
        ]
    }

    /// One damped least-squares step on `q` (in place, clamped to the limits) given `s` holds the
    /// FK of `q` and `e` its [`Self::residual`]. False when the step is degenerate.
    pub(crate) fn step(
        &self,
        arm: &ArmChain,
        s: &ArmScratch,
        jac: &mut Matrix6xX<f64>,
        e: &[f64; 6],
        lambda: f64,
        q: &mut [f64],
    ) -> bool {
        let mut n = Normal::default();
        n.factor(arm, s, jac, self.w, lambda) && n.step(arm, jac, self.w, e, q)
    }
}

/// Squared norm of a residual (the least-squares cost).
#[inline]
pub(crate) fn norm2(e: &[f64; 6]) -> f64 {
    e.iter().map(|x| x * x).sum()
}

/// Rotation vector (axis × angle) of the rotation matrix `m`: from its skew part and trace,
/// with nalgebra's general path near a half turn (where the skew part vanishes).
#[inline]
pub(crate) fn log_map(m: &Matrix3<f64>) -> Vector3<f64> {
    let c = (m[(0, 0)] + m[(1, 1)] + m[(2, 2)] - 1.0) * 0.5;
    if c < -0.9 {
        return Rotation3::from_matrix_unchecked(*m).scaled_axis();
    }
    let v = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5;
    let s = v.norm();
    if s < 1e-12 {
        return v;
    }
    v * (s.atan2(c.min(1.0)) / s)
}

/// The Cholesky factor of the damped normal matrix JᵀWJ + λ(I + diag) at one configuration, for
/// steps towards several targets from it (their orientation weight must be the same).
#[derive(Clone)]
pub(crate) struct Normal {
    l: [[f64; MAX_DOF]; MAX_DOF],
    n: usize,
}

impl Default for Normal {
    fn default() -> Self {
        Normal {
            l: [[0.0; MAX_DOF]; MAX_DOF],
            n: 0,
        }
    }
}

impl Normal {
    /// Jacobian at the FK in `s` (into `jac`) and the factor; false when singular.
    #[allow(clippy::needless_range_loop)] // Cholesky reads best with indices
    pub(crate) fn factor(
        &mut self,
        arm: &ArmChain,
        s: &ArmScratch,
        jac: &mut Matrix6xX<f64>,
        w: f64,
        lambda: f64,
    ) -> bool {
        let n = arm.dof();
        debug_assert!(n <= MAX_DOF);
        self.n = n;
        jacobian(arm, s, jac);
        let a = &mut self.l;
        let w2 = w * w;
        for i in 0..n {
            for j in 0..=i {
                let mut lin = 0.0;
                let mut ang = 0.0;
                for r in 0..3 {
                    lin += jac[(r, i)] * jac[(r, j)];
                    ang += jac[(r + 3, i)] * jac[(r + 3, j)];
                }
                a[i][j] = lin + w2 * ang;
            }
            a[i][i] += lambda * (1.0 + a[i][i]);
        }
        for j in 0..n {
            let mut d = a[j][j];
            for k in 0..j {
                d -= a[j][k] * a[j][k];
            }
            if d <= 1e-300 {
                return false;
            }
            let d = d.sqrt();
            a[j][j] = d;
            for i in j + 1..n {
                let mut x = a[i][j];
                for k in 0..j {
                    x -= a[i][k] * a[j][k];
                }
                a[i][j] = x / d;
            }
        }
        true
    }

    /// q ← clamp(q + (JᵀWJ + λ…)⁻¹ JᵀW e) with the factored matrix and its `jac`.
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn step(
        &self,
        arm: &ArmChain,
        jac: &Matrix6xX<f64>,
        w: f64,
        e: &[f64; 6],
        q: &mut [f64],
    ) -> bool {
        let n = self.n;
        let a = &self.l;
        let mut g = [0.0f64; MAX_DOF];
        for (i, gi) in g.iter_mut().enumerate().take(n) {
            let mut x = 0.0;
            for r in 0..3 {
                x += jac[(r, i)] * e[r] + jac[(r + 3, i)] * w * e[r + 3];
            }
            *gi = x;
        }
        for i in 0..n {
            let mut x = g[i];
            for k in 0..i {
                x -= a[i][k] * g[k];
            }
            g[i] = x / a[i][i];
        }
        for i in (0..n).rev() {
            let mut x = g[i];
            for k in i + 1..n {
                x -= a[k][i] * g[k];
            }
            g[i] = x / a[i][i];
        }
        if g[..n].iter().any(|v| !v.is_finite()) {
            return false;
        }
        for i in 0..n {
            q[i] = (q[i] + g[i]).clamp(arm.lower[i], arm.upper[i]);
        }
        true
    }
}

/// Half the smallest angle between two lattice directions: a lower bound of every direction
/// cell's inscribed radius.
pub(crate) fn inscribed_radius(directions: &[Vector3<f64>]) -> f64 {
    let mut best = std::f64::consts::PI;
    for i in 0..directions.len() {
        for j in i + 1..directions.len() {
            best = best.min(directions[i].dot(&directions[j]).clamp(-1.0, 1.0).acos());
        }
    }
    best / 2.0
}

/// The `k` nearest other lattice directions of every direction (ties to the lower index).
pub(crate) fn direction_neighbours(directions: &[Vector3<f64>], k: usize) -> Vec<Vec<u16>> {
    (0..directions.len())
        .map(|i| {
            let mut o: Vec<(f64, usize)> = (0..directions.len())
                .filter(|&j| j != i)
                .map(|j| (-directions[i].dot(&directions[j]), j))
                .collect();
            o.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            o.iter().take(k).map(|&(_, j)| j as u16).collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The skew/trace log map recovers axis × angle of random rotations of every size, small
    /// ones and ones near a half turn included, at least as closely as nalgebra's.
    #[test]
    fn log_map_recovers_axis_angle() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
        for i in 0..20_000 {
            let axis = nalgebra::Unit::new_normalize(Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ));
            let angle = match i % 4 {
                0 => rng.random_range(0.0..1e-6),
                1 => std::f64::consts::PI - rng.random_range(0.0..1e-3),
                _ => rng.random_range(0.0..std::f64::consts::PI),
            };
            let r = Rotation3::from_axis_angle(&axis, angle);
            let fast = log_map(r.matrix());
            let truth = axis.into_inner() * angle;
            // Near a half turn axis × π and −axis × π are the same rotation.
            let d = (fast - truth).norm().min((fast + truth).norm());
            // (The half-turn fallback is nalgebra's, whose acos loses digits there.)
            let tol = if angle > 2.6 {
                1e-7
            } else {
                1e-12 + 1e-12 * angle
            };
            assert!(d < tol, "angle {angle}: {fast:?} vs {truth:?}");
            let na = r.scaled_axis();
            let dn = (na - truth).norm().min((na + truth).norm());
            assert!(d <= dn.max(tol), "angle {angle}: worse than nalgebra");
        }
    }
}
