//! Damped least squares towards a *bin* rather than a pose: the residual is the pose's distance to
//! the bin's box (position per axis beyond a fraction of the half voxel, approach direction beyond
//! a fraction of the direction cell's inscribed radius, roll beyond a fraction of the half roll
//! bin), so any pose inside the bin is a solution. Used by the completion phase of a build (to
//! reach bins next to reached ones) and by the precision check (IK into a bin). Fixed-size
//! arithmetic: no allocation per step.

use super::grid::{fast_atan2, Bin, Grid};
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

/// Rotation vector (axis × angle) of the rotation matrix `m`: from its skew part and trace (the
/// angle by the polynomial arctangent, within 2e-6 rad: a residual, not a measurement), with
/// nalgebra's general path near a half turn (where the skew part vanishes).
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
    v * (fast_atan2(s, c.min(1.0)) / s)
}

/// The Cholesky factor of the damped normal matrix JᵀWJ + λ(I + diag) at one configuration, for
/// steps towards several targets from it (their orientation weight must be the same). Arms of 4
/// to 7 joints take a path with the size known at compile time (loops unrolled, no index checks);
/// the generic path does the same arithmetic in the same order.
#[derive(Clone)]
pub(crate) struct Normal {
    l: [[f64; MAX_DOF]; MAX_DOF],
    /// Reciprocals of the factor's diagonal (the solves multiply: no division chain).
    inv: [f64; MAX_DOF],
    n: usize,
}

impl Default for Normal {
    fn default() -> Self {
        Normal {
            l: [[0.0; MAX_DOF]; MAX_DOF],
            inv: [0.0; MAX_DOF],
            n: 0,
        }
    }
}

impl Normal {
    /// Jacobian at the FK in `s` (into `jac`) and the factor; false when singular.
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
        let j = jac.as_slice();
        let (l, inv) = (&mut self.l, &mut self.inv);
        match n {
            // (A literal size: the inlined body unrolls for it.)
            4 => factor_body(l, inv, 4, j, w, lambda),
            5 => factor_body(l, inv, 5, j, w, lambda),
            6 => factor_body(l, inv, 6, j, w, lambda),
            7 => factor_body(l, inv, 7, j, w, lambda),
            _ => factor_body(l, inv, n, j, w, lambda),
        }
    }

    /// q ← clamp(q + (JᵀWJ + λ…)⁻¹ JᵀW e) with the factored matrix and its `jac`.
    pub(crate) fn step(
        &self,
        arm: &ArmChain,
        jac: &Matrix6xX<f64>,
        w: f64,
        e: &[f64; 6],
        q: &mut [f64],
    ) -> bool {
        let j = jac.as_slice();
        let mut g = [0.0f64; MAX_DOF];
        let (l, inv) = (&self.l, &self.inv);
        let ok = match self.n {
            4 => solve_body(l, inv, 4, j, w, e, &mut g),
            5 => solve_body(l, inv, 5, j, w, e, &mut g),
            6 => solve_body(l, inv, 6, j, w, e, &mut g),
            7 => solve_body(l, inv, 7, j, w, e, &mut g),
            n => solve_body(l, inv, n, j, w, e, &mut g),
        };
        if !ok {
            return false;
        }
        for (i, qi) in q.iter_mut().enumerate().take(self.n) {
            *qi = (*qi + g[i]).clamp(arm.lower[i], arm.upper[i]);
        }
        true
    }
}

/// The factor of an `n`-joint arm's damped normal matrix into `a` from the column-major 6 × n
/// Jacobian `j`. `#[inline(always)]`: [`Normal::factor`] unrolls it for the literal sizes.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // Cholesky reads best with indices
fn factor_body(
    a: &mut [[f64; MAX_DOF]; MAX_DOF],
    inv: &mut [f64; MAX_DOF],
    n: usize,
    j: &[f64],
    w: f64,
    lambda: f64,
) -> bool {
    let j = &j[..6 * n];
    let w2 = w * w;
    for i in 0..n {
        for k in 0..=i {
            let (ci, ck) = (&j[6 * i..6 * i + 6], &j[6 * k..6 * k + 6]);
            let lin = ci[0] * ck[0] + ci[1] * ck[1] + ci[2] * ck[2];
            let ang = ci[3] * ck[3] + ci[4] * ck[4] + ci[5] * ck[5];
            a[i][k] = lin + w2 * ang;
        }
        a[i][i] += lambda * (1.0 + a[i][i]);
    }
    for c in 0..n {
        let mut d = a[c][c];
        for k in 0..c {
            d -= a[c][k] * a[c][k];
        }
        if d <= 1e-300 {
            return false;
        }
        let d = d.sqrt();
        let r = 1.0 / d;
        a[c][c] = d;
        inv[c] = r;
        for i in c + 1..n {
            let mut x = a[i][c];
            for k in 0..c {
                x -= a[i][k] * a[c][k];
            }
            a[i][c] = x * r;
        }
    }
    true
}

/// g ← (L Lᵀ)⁻¹ JᵀW e for the factor `a` of an `n`-joint arm; false when not finite.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn solve_body(
    a: &[[f64; MAX_DOF]; MAX_DOF],
    inv: &[f64; MAX_DOF],
    n: usize,
    j: &[f64],
    w: f64,
    e: &[f64; 6],
    g: &mut [f64; MAX_DOF],
) -> bool {
    let j = &j[..6 * n];
    let (e3, e4, e5) = (w * e[3], w * e[4], w * e[5]);
    for i in 0..n {
        let c = &j[6 * i..6 * i + 6];
        g[i] = c[0] * e[0] + c[1] * e[1] + c[2] * e[2] + c[3] * e3 + c[4] * e4 + c[5] * e5;
    }
    for i in 0..n {
        let mut x = g[i];
        for k in 0..i {
            x -= a[i][k] * g[k];
        }
        g[i] = x * inv[i];
    }
    for i in (0..n).rev() {
        let mut x = g[i];
        for k in i + 1..n {
            x -= a[k][i] * g[k];
        }
        g[i] = x * inv[i];
    }
    g[..n].iter().all(|v| v.is_finite())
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

    /// The damped normal-equation step (unrolled paths for 4 and 7 joints, and the generic one)
    /// equals nalgebra's solve of (JᵀWJ + λ(I + diag JᵀWJ)) dq = JᵀW e, clamped to the limits.
    #[test]
    fn normal_step_matches_a_dense_solve() {
        use crate::kinematics::fk_all;
        use crate::robot::{resolve_robot, Robot, Side};
        use nalgebra::{DMatrix, DVector};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(21);
        for name in ["g1", "h1"] {
            let robot = Robot::load(&resolve_robot(name).unwrap()).unwrap();
            let arm = robot.arm(Side::Left);
            let n = arm.dof();
            let mut s = ArmScratch::new(arm);
            let mut jac = Matrix6xX::zeros(n);
            for _ in 0..500 {
                let q: Vec<f64> = (0..n)
                    .map(|i| rng.random_range(arm.lower[i]..arm.upper[i]))
                    .collect();
                let e: [f64; 6] = std::array::from_fn(|_| rng.random_range(-0.05..0.05));
                let (w, lambda) = (rng.random_range(0.01..0.2), 1e-3);
                fk_all(arm, &mut s, &q);
                let mut normal = Normal::default();
                assert!(normal.factor(arm, &s, &mut jac, w, lambda));
                let mut q1 = q.clone();
                assert!(normal.step(arm, &jac, w, &e, &mut q1));
                // Reference: dense normal equations.
                let wd = DMatrix::from_diagonal(&DVector::from_vec(vec![
                    1.0,
                    1.0,
                    1.0,
                    w * w,
                    w * w,
                    w * w,
                ]));
                let j = DMatrix::from_column_slice(6, n, jac.as_slice());
                let mut a = j.transpose() * &wd * &j;
                for i in 0..n {
                    a[(i, i)] += lambda * (1.0 + a[(i, i)]);
                }
                let mut ew = DVector::from_column_slice(&e);
                for r in 3..6 {
                    ew[r] *= w;
                }
                let dq = a.cholesky().unwrap().solve(&(j.transpose() * ew));
                for i in 0..n {
                    let want = (q[i] + dq[i]).clamp(arm.lower[i], arm.upper[i]);
                    assert!(
                        (q1[i] - want).abs() < 1e-9 * (1.0 + dq[i].abs()),
                        "{name} joint {i}"
                    );
                }
                // The generic path does the same arithmetic.
                let mut l = [[0.0; MAX_DOF]; MAX_DOF];
                let mut inv = [0.0; MAX_DOF];
                assert!(factor_body(&mut l, &mut inv, n, jac.as_slice(), w, lambda));
                let mut g = [0.0; MAX_DOF];
                assert!(solve_body(&l, &inv, n, jac.as_slice(), w, &e, &mut g));
                for i in 0..n {
                    assert_eq!(normal.l[i][..n], l[i][..n]);
                    let want = (q[i] + g[i]).clamp(arm.lower[i], arm.upper[i]);
                    assert_eq!(q1[i], want, "{name}: generic path, joint {i}");
                }
            }
        }
    }

    /// The skew/trace log map recovers axis × angle of random rotations of every size, small
    /// ones and ones near a half turn included: the axis exactly, the angle within the
    /// polynomial arctangent's bound.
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
            // (The half-turn fallback is nalgebra's, whose acos loses digits there; elsewhere
            // the angle is the polynomial arctangent's and the axis exact.)
            let half_turn = angle.cos() < -0.9;
            let tol = if half_turn { 1e-7 } else { 2e-6 };
            assert!(d < tol, "angle {angle}: {fast:?} vs {truth:?}");
            if angle > 1e-9 && !half_turn {
                let axis_err = (fast.normalize() - axis.into_inner()).norm();
                assert!(axis_err < 1e-9, "angle {angle}: axis off by {axis_err}");
            }
        }
    }
}
