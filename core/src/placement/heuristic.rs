//! The reference's heuristic baseline (Sec. IV-C): default tool mount; the base aligns the arm
//! workspace centre with the midpoint of the targets and faces the mean tool direction.
//!
//! Given the tool-base poses {ᵂp_i^L, ᵂR_i^L} and {ᵂp_j^R, ᵂR_j^R} and the left map's centre
//! ᴮc_L = (c_x, c_y, c_z) (centroid of the reachable voxels):
//! p_m = ½(mean_i p_i^L + mean_j p_j^R), ā = mean of every tool x axis ᵂR·e_x,
//! ᵂp_B = (p_m − c_z e_z) − c_x [ā_x, ā_y, 0]/‖[ā_x, ā_y]‖, ψ = atan2(ā_y, ā_x).
//! With one arm in use, p_m is that arm's mean.
//!
//! The pelvis height is the robot's, so the formula's z is met through the table height: the table
//! goes to the height that puts ᵂp_B,z at the standing height, clamped to its range (then a crouch,
//! if the robot has one, takes up what remains).

use super::base_grid::BaseGrid;
use nalgebra::{Isometry3, Vector3};

/// The formula: (ᵂp_B, ψ) from the two arms' tool-base poses and the map centre (left arm, B).
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// use trocar::placement::heuristic::heuristic_formula;
/// // One tool base at (1, 0, 1) pointing along +x, one at (1, 0.2, 1) pointing along +y.
/// let l = [Isometry3::translation(1.0, 0.0, 1.0)];
/// let r = [Isometry3::new(Vector3::new(1.0, 0.2, 1.0), Vector3::z() * std::f64::consts::FRAC_PI_2)];
/// let (p, psi) = heuristic_formula(&l, &r, &Vector3::new(0.3, 0.15, 0.2)).unwrap();
/// assert!((psi - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
/// let back = 0.3 / 2f64.sqrt();
/// assert!((p - Vector3::new(1.0 - back, 0.1 - back, 0.8)).norm() < 1e-12);
/// ```
pub fn heuristic_formula(
    left: &[Isometry3<f64>],
    right: &[Isometry3<f64>],
    centre: &Vector3<f64>,
) -> Option<(Vector3<f64>, f64)> {
    let mean = |v: &[Isometry3<f64>]| {
        (!v.is_empty())
            .then(|| v.iter().map(|t| t.translation.vector).sum::<Vector3<f64>>() / v.len() as f64)
    };
    let pm = match (mean(left), mean(right)) {
        (Some(a), Some(b)) => (a + b) / 2.0,
        (Some(a), None) | (None, Some(a)) => a,
        (None, None) => return None,
    };
    let n = (left.len() + right.len()) as f64;
    let a: Vector3<f64> = left
        .iter()
        .chain(right)
        .map(|t| t.rotation * Vector3::x())
        .sum::<Vector3<f64>>()
        / n;
    let h = a.xy().norm();
    if h < 1e-12 {
        return None; // tools vertical on average: no facing direction
    }
    let dir = Vector3::new(a.x / h, a.y / h, 0.0);
    let p = (pm - Vector3::z() * centre.z) - dir * centre.x;
    Some((p, a.y.atan2(a.x)))
}

/// The table height and pelvis z realizing the formula's base z (given at table height `h0`):
/// the table first, clamped to its range, then a crouch within the grid's levels.
pub fn heuristic_heights(grid: &BaseGrid, formula_z_at_h0: f64, h0: f64) -> (f64, f64) {
    let [lo, hi] = [
        grid.table_heights[0],
        *grid
            .table_heights
            .last()
            .expect("at least one table height"),
    ];
    // Base z relative to the table at h0 is formula_z_at_h0 − h0; keep it.
    let rel = formula_z_at_h0 - h0;
    let z_stand = grid.standing_z - grid.crouches[0];
    let h = (z_stand - rel).clamp(lo, hi);
    let z_lo = grid.standing_z - grid.crouches.last().copied().unwrap_or(0.0);
    let z = (rel + h).clamp(z_lo, z_stand);
    (h, z)
}
