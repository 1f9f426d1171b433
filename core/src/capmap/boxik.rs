//! Damped least squares towards a *bin* rather than a pose: the residual is the pose's distance to
//! the bin's exact shape (position per axis beyond the half voxel, approach direction across the
//! planes of its direction's Voronoi cell, roll beyond the half roll bin, each less a margin), so
//! any pose inside the bin is a solution. Used by the completion phase of a build (to reach bins
//! next to reached ones) and by the precision check (IK into a bin). Fixed-size arithmetic: no
//! allocation per step.

use super::grid::{Bin, Grid};
use crate::kinematics::{jacobian, ArmChain, ArmScratch, Frame};
use crate::linalg::{cholesky, substitute, Square, MAX_DOF};
use nalgebra::{Matrix6xX, Vector3};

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

/// Planes bounding each lattice direction's Voronoi cell: direction `x` is nearer lattice point
/// `k` than any other (the grid's direction bin) iff `n · x ≥ 0` for every plane normal `n` of
/// `k`. The normals are those towards the nearest [`CELL_PLANES`] other points, a superset of
/// the cell's faces on the near-uniform lattice (tested).
pub(crate) struct CellPlanes {
    normals: Vec<Vector3<f64>>,
    per: usize,
}

/// Planes kept per direction cell.
pub(crate) const CELL_PLANES: usize = 10;

impl CellPlanes {
    pub(crate) fn new(directions: &[Vector3<f64>]) -> CellPlanes {
        let per = CELL_PLANES.min(directions.len().saturating_sub(1));
        let nbrs = direction_neighbours(directions, per);
        let mut normals = Vec::with_capacity(directions.len() * per);
        for (k, nk) in nbrs.iter().enumerate() {
            for &j in nk {
                normals.push((directions[k] - directions[j as usize]).normalize());
            }
        }
        CellPlanes { normals, per }
    }

    /// The plane normals of direction `k`'s cell.
    #[inline]
    pub(crate) fn of(&self, k: usize) -> &[Vector3<f64>] {
        &self.normals[k * self.per..(k + 1) * self.per]
    }
}

/// A bin as an IK target by its exact shape: the voxel (per axis), the approach direction's
/// Voronoi cell (its planes) and the roll interval, each shrunk by a margin of `(1 − aim)` times
/// its half-width, so that a pose with zero residual lies in the bin. (An earlier target, the
/// inscribed box — the direction within the cell's inscribed radius — left out the cell's
/// corners, a fifth of its area: there lay 99 % of the bins H1's completion missed, the 4-DoF
/// arm's orientations at a position being a curve that clips many cells only there.)
#[derive(Clone, Copy)]
pub(crate) struct CellTarget<'a> {
    grid: &'a Grid,
    planes: &'a [Vector3<f64>],
    k: usize,
    p: Vector3<f64>,
    pos: f64,
    /// Each plane must be cleared by this much (`n · x ≥ margin`).
    margin: f64,
    roll_c: f64,
    roll: f64,
    /// Orientation weight (m/rad): the half voxel over the smaller angular half-width.
    pub(crate) w: f64,
}

impl<'a> CellTarget<'a> {
    /// The bin `b` of `grid`; `planes` of its lattice; `dir_half` the cells' inscribed radius.
    pub(crate) fn new(
        grid: &'a Grid,
        planes: &'a CellPlanes,
        b: Bin,
        dir_half: f64,
        aim: f64,
    ) -> CellTarget<'a> {
        let (k, r) = grid.split(b.orientation);
        let (pos, roll) = grid.half_widths();
        CellTarget {
            grid,
            planes: planes.of(k as usize),
            k: k as usize,
            p: grid.voxel_center(b.voxel),
            pos: pos * aim,
            margin: ((1.0 - aim) * dir_half).sin(),
            roll_c: grid.roll_center(r),
            roll: roll * aim,
            w: pos / roll.min(dir_half),
        }
    }

    /// Weighted dead-zone residual of pose `f` (target minus current: position, then the
    /// world-frame rotation vector that takes `f` towards the bin): zero inside the shrunk bin.
    #[inline]
    pub(crate) fn residual(&self, f: &Frame) -> [f64; 6] {
        let dp = self.p - f.p;
        let x: Vector3<f64> = f.r.column(0).into();
        let y: Vector3<f64> = f.r.column(1).into();
        // Tilt x across every plane it is short of: rotating x by v (x × n)/|x × n|² raises n · x
        // by v to first order.
        let mut rot = Vector3::zeros();
        for n in self.planes {
            let v = self.margin - n.dot(&x);
            if v > 0.0 {
                let c = x.cross(n);
                rot += c * (v.min(1.0) / c.norm_squared().max(1e-6));
            }
        }
        // Roll about x (the roll grows with a positive turn about the approach direction).
        let mut d = self.grid.roll_of_fast(self.k, &x, &y) - self.roll_c;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d < -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        rot -= x * shrink(d, self.roll);
        [
            shrink(dp.x, self.pos),
            shrink(dp.y, self.pos),
            shrink(dp.z, self.pos),
            self.w * rot.x,
            self.w * rot.y,
            self.w * rot.z,
        ]
    }

    /// One damped least-squares step on `q` (in place, within the limits: see [`Normal::step`])
    /// given `s` holds the FK of `q` and `e` its [`Self::residual`]; `normal` is scratch. False
    /// when the step is degenerate.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step(
        &self,
        arm: &ArmChain,
        s: &ArmScratch,
        jac: &mut Matrix6xX<f64>,
        e: &[f64; 6],
        lambda: f64,
        q: &mut [f64],
        normal: &mut Normal,
        hold_limits: bool,
    ) -> bool {
        normal.factor(arm, s, jac, self.w, lambda)
            && normal.step(arm, jac, self.w, e, q, hold_limits)
    }
}

/// Squared norm of a residual (the least-squares cost).
#[inline]
pub(crate) fn norm2(e: &[f64; 6]) -> f64 {
    e.iter().map(|x| x * x).sum()
}

/// The Cholesky factor of the damped normal matrix JᵀWJ + λ(I + diag) at one configuration, for
/// steps towards several targets from it (their orientation weight must be the same). Arms of 4
/// to 7 joints take a path with the size known at compile time (loops unrolled, no index checks);
/// the generic path does the same arithmetic in the same order.
#[derive(Clone)]
pub(crate) struct Normal {
    l: Square,
    /// Reciprocals of the factor's diagonal (the solves multiply: no division chain).
    inv: [f64; MAX_DOF],
    n: usize,
    /// Columns of the matrix's inverse solved so far (column `i` when bit `i` of `have` is
    /// set), for holding joints at their limits; cleared by every factor.
    inverse: Square,
    have: u32,
}

impl Default for Normal {
    fn default() -> Self {
        Normal {
            l: [[0.0; MAX_DOF]; MAX_DOF],
            inv: [0.0; MAX_DOF],
            n: 0,
            inverse: [[0.0; MAX_DOF]; MAX_DOF],
            have: 0,
        }
    }
}

/// Most joints [`Normal::step`] holds at a limit in one step.
const MAX_HELD: usize = 4;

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
        self.have = 0;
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
    ///
    /// `hold_limits`: the joints this step would carry past a limit are held at it instead, and
    /// the step is re-solved for the others — the damped least-squares step with those joints
    /// fixed, so the free joints make up for them (a plain clamp leaves the others where the
    /// unconstrained step put them). Joints the re-solved step carries past a limit join the
    /// held ones (three passes, at most [`MAX_HELD`] joints).
    pub(crate) fn step(
        &mut self,
        arm: &ArmChain,
        jac: &Matrix6xX<f64>,
        w: f64,
        e: &[f64; 6],
        q: &mut [f64],
        hold_limits: bool,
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
        if hold_limits {
            let (l, inv, cols, have) = (&self.l, &self.inv, &mut self.inverse, &mut self.have);
            match self.n {
                4 => hold_body(l, inv, cols, have, 4, arm, q, &mut g),
                5 => hold_body(l, inv, cols, have, 5, arm, q, &mut g),
                6 => hold_body(l, inv, cols, have, 6, arm, q, &mut g),
                7 => hold_body(l, inv, cols, have, 7, arm, q, &mut g),
                n => hold_body(l, inv, cols, have, n, arm, q, &mut g),
            }
        }
        for (i, qi) in q.iter_mut().enumerate().take(self.n) {
            *qi = (*qi + g[i]).clamp(arm.lower[i], arm.upper[i]);
        }
        true
    }
}

/// The step `g` (from `q`, unconstrained on entry) with the joints it carries past a limit held
/// there: with C those joints and δ their moves to the limit, g = g₀ − A⁻¹E_C μ where
/// (A⁻¹)_CC μ = g₀_C − δ (the minimiser of the damped quadratic with g_C = δ). Columns of A⁻¹
/// come from the factor `a` and are kept in `cols` for the other targets of the same factor.
/// Leaves `g` as it was when the held system is singular or all joints would be held.
#[inline(always)]
#[allow(clippy::needless_range_loop, clippy::too_many_arguments)]
fn hold_body(
    a: &Square,
    inv: &[f64; MAX_DOF],
    cols: &mut Square,
    have: &mut u32,
    n: usize,
    arm: &ArmChain,
    q: &[f64],
    g: &mut [f64; MAX_DOF],
) {
    let g0 = *g;
    let (lo, hi) = (&arm.lower[..n], &arm.upper[..n]);
    let mut held = [0usize; MAX_HELD];
    let mut delta = [0.0f64; MAX_HELD];
    let mut is_held = [false; MAX_DOF];
    let mut k = 0;
    for _pass in 0..3 {
        let k0 = k;
        for i in 0..n {
            let x = q[i] + g[i];
            if k < MAX_HELD && !is_held[i] && (x > hi[i] || x < lo[i]) {
                is_held[i] = true;
                held[k] = i;
                delta[k] = x.clamp(lo[i], hi[i]) - q[i];
                k += 1;
                if *have & (1 << i) == 0 {
                    *have |= 1 << i;
                    // Column i of A⁻¹: L Lᵀ x = e_i.
                    let x = &mut cols[i];
                    x[..n].fill(0.0);
                    x[i] = 1.0;
                    substitute(a, inv, n, x);
                }
            }
        }
        if k == k0 || k == n {
            return;
        }
        // (A⁻¹)_CC μ = g₀_C − δ by Cholesky (the block of an SPD matrix's inverse is SPD).
        let mut s = [[0.0f64; MAX_HELD]; MAX_HELD];
        let mut s_inv = [0.0f64; MAX_HELD];
        let mut mu = [0.0f64; MAX_HELD];
        for r in 0..k {
            for c in 0..r + 1 {
                s[r][c] = cols[held[c]][held[r]];
            }
            mu[r] = g0[held[r]] - delta[r];
        }
        if !cholesky(&mut s, &mut s_inv, k) {
            return;
        }
        substitute(&s, &s_inv, k, &mut mu);
        let mut next = g0;
        for c in 0..k {
            for i in 0..n {
                next[i] -= cols[held[c]][i] * mu[c];
            }
        }
        if !next[..n].iter().all(|v| v.is_finite()) {
            return;
        }
        *g = next;
    }
}

/// The factor of an `n`-joint arm's damped normal matrix into `a` from the column-major 6 × n
/// Jacobian `j`. `#[inline(always)]`: [`Normal::factor`] unrolls it for the literal sizes.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // Cholesky reads best with indices
fn factor_body(
    a: &mut Square,
    inv: &mut [f64; MAX_DOF],
    n: usize,
    j: &[f64],
    w: f64,
    lambda: f64,
) -> bool {
    let j = &j[..6 * n];
    let w2 = w * w;
    for i in 0..n {
        // (`0..i + 1`, not `0..=i`: an inclusive range keeps the loop from unrolling.)
        for k in 0..i + 1 {
            let (ci, ck) = (&j[6 * i..6 * i + 6], &j[6 * k..6 * k + 6]);
            let lin = ci[0] * ck[0] + ci[1] * ck[1] + ci[2] * ck[2];
            let ang = ci[3] * ck[3] + ci[4] * ck[4] + ci[5] * ck[5];
            a[i][k] = lin + w2 * ang;
        }
        a[i][i] += lambda * (1.0 + a[i][i]);
    }
    cholesky(a, inv, n)
}

/// g ← (L Lᵀ)⁻¹ JᵀW e for the factor `a` of an `n`-joint arm; false when not finite.
#[inline(always)]
#[allow(clippy::needless_range_loop)]
fn solve_body(
    a: &Square,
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
    substitute(a, inv, n, g);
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
    use crate::capmap::validate::random_unit;
    use nalgebra::Rotation3;
    use rand::{Rng, SeedableRng};

    /// The damped normal equations (JᵀWJ + λ(I + diag JᵀWJ), JᵀW e) as dense matrices, W the
    /// position and orientation weights (1, 1, 1, w², w², w²): the reference of the solves.
    fn dense_normal(
        jac: &Matrix6xX<f64>,
        w: f64,
        lambda: f64,
        e: &[f64; 6],
    ) -> (nalgebra::DMatrix<f64>, nalgebra::DVector<f64>) {
        use nalgebra::{DMatrix, DVector};
        let n = jac.ncols();
        let wd =
            DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0, 1.0, w * w, w * w, w * w]));
        let j = DMatrix::from_column_slice(6, n, jac.as_slice());
        let mut a = j.transpose() * &wd * &j;
        for i in 0..n {
            a[(i, i)] += lambda * (1.0 + a[(i, i)]);
        }
        let mut ew = DVector::from_column_slice(e);
        for r in 3..6 {
            ew[r] *= w;
        }
        (a, j.transpose() * ew)
    }

    /// The damped normal-equation step (unrolled paths for 4 and 7 joints, and the generic one)
    /// equals nalgebra's solve of (JᵀWJ + λ(I + diag JᵀWJ)) dq = JᵀW e, clamped to the limits.
    #[test]
    fn normal_step_matches_a_dense_solve() {
        use crate::kinematics::fk_all;
        use crate::robot::{resolve_robot, Robot, Side};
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
                assert!(normal.step(arm, &jac, w, &e, &mut q1, false));
                // Reference: dense normal equations.
                let (a, b) = dense_normal(&jac, w, lambda, &e);
                let dq = a.cholesky().unwrap().solve(&b);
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

    /// Holding limits: the step equals a dense solve of the damped normal equations with the held
    /// joints fixed at their limits (the same passes: joints the step carries past a limit join
    /// the held ones), and where one pass held the joints the plain step clamps, its damped cost
    /// is no higher than the clamped step's. Configurations at and near the limits, 4 and 7 joints.
    #[test]
    fn held_step_solves_the_problem_with_the_held_joints_fixed() {
        use crate::kinematics::fk_all;
        use crate::robot::{resolve_robot, Robot, Side};
        use nalgebra::{DMatrix, DVector};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(22);
        let (mut held_cases, mut multi, mut compared) = (0, 0, 0);
        for name in ["g1", "h1", "h1_2"] {
            let robot = Robot::load(&resolve_robot(name).unwrap()).unwrap();
            let arm = robot.arm(Side::Left);
            let n = arm.dof();
            let mut s = ArmScratch::new(arm);
            let mut jac = Matrix6xX::zeros(n);
            for _ in 0..2000 {
                let q: Vec<f64> = (0..n)
                    .map(|i| match rng.random_range(0..4) {
                        0 => arm.lower[i],
                        1 => arm.upper[i],
                        2 => arm.upper[i] - rng.random_range(0.0..0.05),
                        _ => rng.random_range(arm.lower[i]..arm.upper[i]),
                    })
                    .collect();
                let e: [f64; 6] = std::array::from_fn(|_| rng.random_range(-0.08..0.08));
                let (w, lambda) = (rng.random_range(0.01..0.2), 1e-3);
                fk_all(arm, &mut s, &q);
                let mut normal = Normal::default();
                assert!(normal.factor(arm, &s, &mut jac, w, lambda));
                let (mut clamped, mut held) = (q.clone(), q.clone());
                assert!(normal.step(arm, &jac, w, &e, &mut clamped, false));
                assert!(normal.step(arm, &jac, w, &e, &mut held, true));
                // Reference: dense damped normal equations, joints fixed as they are held.
                let (a, b) = dense_normal(&jac, w, lambda, &e);
                let g0 = a.clone().cholesky().unwrap().solve(&b);
                let mut g = g0.clone();
                let mut fixed: Vec<(usize, f64)> = Vec::new();
                let mut passes = 0;
                for _ in 0..3 {
                    let new: Vec<usize> = (0..n)
                        .filter(|&i| {
                            let x = q[i] + g[i];
                            !fixed.iter().any(|f| f.0 == i)
                                && (x > arm.upper[i] || x < arm.lower[i])
                        })
                        .collect();
                    let room = MAX_HELD - fixed.len();
                    for &i in new.iter().take(room) {
                        let x = (q[i] + g[i]).clamp(arm.lower[i], arm.upper[i]);
                        fixed.push((i, x - q[i]));
                    }
                    if new.is_empty() || room == 0 || fixed.len() == n {
                        break;
                    }
                    passes += 1;
                    let free: Vec<usize> = (0..n)
                        .filter(|i| !fixed.iter().any(|f| f.0 == *i))
                        .collect();
                    let af = DMatrix::from_fn(free.len(), free.len(), |r, c| a[(free[r], free[c])]);
                    let rhs = DVector::from_fn(free.len(), |r, _| {
                        b[free[r]] - fixed.iter().map(|&(c, d)| a[(free[r], c)] * d).sum::<f64>()
                    });
                    let gf = af.cholesky().unwrap().solve(&rhs);
                    for (r, &i) in free.iter().enumerate() {
                        g[i] = gf[r];
                    }
                    for &(c, d) in &fixed {
                        g[c] = d;
                    }
                }
                if passes > 0 {
                    held_cases += 1;
                    multi += (passes > 1) as u32;
                }
                for i in 0..n {
                    let want = (q[i] + g[i]).clamp(arm.lower[i], arm.upper[i]);
                    assert!(
                        (held[i] - want).abs() < 1e-9 * (1.0 + g0[i].abs()),
                        "{name} joint {i}: {} vs {want} (held {fixed:?})",
                        held[i]
                    );
                }
                // One pass holding what the plain step clamps: the clamped step is feasible for
                // the held problem, whose minimiser is no worse.
                let clamps: Vec<usize> = (0..n).filter(|&i| clamped[i] != q[i] + g0[i]).collect();
                let single = passes == 1
                    && fixed.iter().map(|f| f.0).eq(clamps.iter().copied())
                    && (0..n)
                        .all(|i| (q[i] + g[i]) >= arm.lower[i] && (q[i] + g[i]) <= arm.upper[i]);
                if single {
                    let cost = |x: &[f64]| {
                        let d = DVector::from_fn(n, |i, _| x[i] - q[i]);
                        0.5 * (d.transpose() * &a * &d)[0] - b.dot(&d)
                    };
                    let (ch, cc) = (cost(&held), cost(&clamped));
                    assert!(
                        ch <= cc + 1e-12 * cc.abs().max(1e-12),
                        "{name}: {ch} > {cc}"
                    );
                    compared += 1;
                }
            }
        }
        eprintln!("held in {held_cases} steps, {multi} of them in passes after the first; {compared} costs compared");
        assert!(
            held_cases > 500 && multi > 10 && compared > 100,
            "{held_cases} {multi} {compared}"
        );
    }

    /// The planes of a cell hold exactly the directions whose nearest lattice point it is, for
    /// lattices from coarse to finer than the reference grid's.
    #[test]
    fn cell_planes_bound_the_direction_cells() {
        use crate::capmap::direction::DirectionLattice;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(31);
        for n in [12, 20, 50, 100, 200, 400] {
            let lattice = DirectionLattice::new(n);
            let planes = CellPlanes::new(lattice.directions());
            for _ in 0..20_000 {
                let x = random_unit(&mut rng);
                let k = lattice.nearest_brute_force(&x);
                let inside = |c: usize| planes.of(c).iter().all(|p| p.dot(&x) >= -1e-12);
                assert!(inside(k), "{n} directions: {x:?} outside its own cell {k}");
                // Another cell claims x only on a shared face (a tie).
                let j = lattice.nearest_brute_force(&(x + random_unit(&mut rng) * 0.3));
                if j != k && inside(j) {
                    let dk = x.dot(&lattice.direction(k));
                    let dj = x.dot(&lattice.direction(j));
                    assert!((dk - dj).abs() < 1e-9, "{n}: {x:?} in cells {k} and {j}");
                }
            }
        }
    }

    /// Zero residual only inside the bin, and plain Gauss–Newton on the pose alone (no arm)
    /// walks poses from around a bin into it: the signs and first-order sizes of the tilt and
    /// roll terms. Corners of the direction cell included (poses there start outside the
    /// inscribed box).
    #[test]
    fn cell_target_is_zero_inside_and_leads_into_the_bin() {
        use crate::capmap::grid::{GridParams, VoxelBox};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(32);
        for (dirs, rolls) in [(50, 8), (100, 12)] {
            let g = Grid::new(
                GridParams {
                    voxel: 0.02,
                    directions: dirs,
                    rolls,
                },
                VoxelBox {
                    lo: [-4, -4, -4],
                    dims: [8, 8, 8],
                },
            )
            .unwrap();
            let planes = CellPlanes::new(g.lattice().directions());
            let half = inscribed_radius(g.lattice().directions());
            let (mut zero_in, mut led, mut corners, trials) = (0, 0, 0, 3000);
            for _ in 0..trials {
                let b = Bin {
                    voxel: rng.random_range(0..g.voxel_count() as u32),
                    orientation: rng.random_range(0..g.orientations() as u32),
                };
                let t = CellTarget::new(&g, &planes, b, half, 0.95);
                // A pose up to a bin-width or so away from the bin's centre.
                let axis = nalgebra::Unit::new_normalize(random_unit(&mut rng));
                let tilt = Rotation3::from_axis_angle(&axis, rng.random_range(0.0..0.6));
                let mut f = Frame {
                    r: tilt.matrix() * g.orientation_matrix(b.orientation),
                    p: g.voxel_center(b.voxel)
                        + random_unit(&mut rng) * rng.random_range(0.0..0.02),
                };
                let e = t.residual(&f);
                if norm2(&e) == 0.0 {
                    zero_in += 1;
                    assert_eq!(
                        g.discretize_frame(&f),
                        Some(b),
                        "zero residual outside the bin"
                    );
                }
                // (A step ends on the shrunk bin's boundary, up to rounding: 1e-18 m.)
                let done = |e: &[f64; 6]| norm2(e) < 1e-24;
                for _ in 0..20 {
                    let e = t.residual(&f);
                    if done(&e) {
                        break;
                    }
                    let w = Vector3::new(e[3], e[4], e[5]) / t.w;
                    f.r = Rotation3::new(w).matrix() * f.r;
                    f.p += Vector3::new(e[0], e[1], e[2]);
                }
                if done(&t.residual(&f)) {
                    assert_eq!(g.discretize_frame(&f), Some(b));
                    led += 1;
                    // Outside the cell's inscribed cone: a corner.
                    let x: Vector3<f64> = f.r.column(0).into();
                    let k = g.split(b.orientation).0 as usize;
                    corners += (x.dot(&g.lattice().direction(k)).acos() > half) as u32;
                }
            }
            assert!(zero_in > 0, "no start inside a bin");
            assert!(
                led as f64 > 0.99 * trials as f64,
                "{dirs} × {rolls}: {led} of {trials} led into their bin"
            );
            // It leads into the cells' corners too.
            assert!(
                corners > 0,
                "{dirs} × {rolls}: none ended outside the inscribed cone"
            );
        }
    }
}
