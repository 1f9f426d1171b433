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
use super::exact::Feasible;
use super::method::{HumanoidPlacement, Method, Placement, Problem, Status};
use super::mount::Mount;
use super::setup::{coverage, infeasible, port_list, Setup};
use super::PlacementError;
use crate::robot::Side;
use crate::task::base_region::{BasePose, BaseRegion};
use nalgebra::{Isometry3, Vector3};
use std::time::Instant;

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

pub(crate) fn plan_heuristic(
    problem: &Problem,
    setups: &[Setup],
    t: Instant,
) -> Result<Placement, PlacementError> {
    let p = problem.procedure;
    let h0 = problem.targets.h0;
    // Each humanoid's formula; the shared table height is the mean of what each asks for.
    let mut bases = Vec::new();
    let mut wanted = Vec::new();
    for s in setups {
        let poses = |side: Side| -> Vec<Isometry3<f64>> {
            s.ports[side.index()]
                .map(|p| p.tool_bases().copied().collect())
                .unwrap_or_default()
        };
        let Some((pb, yaw)) = heuristic_formula(
            &poses(Side::Left),
            &poses(Side::Right),
            &s.model.arm(Side::Left).map_centre,
        ) else {
            return Ok(infeasible(
                Method::Heuristic,
                p,
                "the heuristic has no targets or no mean tool direction".into(),
                t,
            ));
        };
        let (h, _) = heuristic_heights(&s.grid, pb.z, h0);
        wanted.push(h);
        bases.push((pb, yaw));
    }
    let [lo, hi] = p.table.height_range;
    let table_height = (wanted.iter().sum::<f64>() / wanted.len() as f64).clamp(lo, hi);
    let mut humanoids: Vec<HumanoidPlacement> = Vec::new();
    let mut placed: Vec<(&BaseRegion, BasePose)> = Vec::new();
    for (i, (s, (pb, yaw))) in setups.iter().zip(&bases).enumerate() {
        let z_lo = s.grid.standing_z - s.grid.crouches.last().copied().unwrap_or(0.0);
        let z_hi = s.grid.standing_z - s.grid.crouches[0];
        let z = (pb.z - h0 + table_height).clamp(z_lo, z_hi);
        let feas = Feasible {
            region: &s.region,
            table_height,
            others: &placed,
            spacing: p.room.robot_spacing,
        };
        // The formula's base; when it violates S_B (on the table) or the spacing, the nearest
        // admissible position with the same yaw (documented deviation, reported in `note`).
        let Some((x, y, moved)) = nearest_feasible(&feas, pb.x, pb.y, *yaw, z - table_height, 1.5)
        else {
            return Ok(infeasible(
                Method::Heuristic,
                p,
                format!(
                    "humanoid {i} ({}): no admissible base within 1.5 m of the heuristic's ({:.3}, {:.3}) m at yaw {:.1}°",
                    s.model.name(),
                    pb.x,
                    pb.y,
                    yaw.to_degrees()
                ),
                t,
            ));
        };
        let base = BasePose { x, y, z, yaw: *yaw };
        let note = (moved > 0.0).then(|| {
            format!(
                "the formula's base ({:.3}, {:.3}) m violates S_B or the spacing; moved {:.3} m to the nearest admissible position (same yaw)",
                pb.x, pb.y, moved
            )
        });
        let t_mount = s.model.robot.config.tool_mount.translation;
        let mounts = [Mount::identity(t_mount), Mount::identity(t_mount)];
        placed.push((&s.region, base));
        humanoids.push(HumanoidPlacement {
            humanoid: i,
            robot: s.model.name().to_string(),
            base,
            mounts,
            ports: port_list(s),
            score: None,
            map_coverage: coverage(s, h0, &base, table_height, &mounts),
            note,
        });
    }
    Ok(Placement {
        method: Method::Heuristic,
        procedure: p.name.clone(),
        status: Status::Feasible,
        table_height,
        humanoids,
        robots_clear: None,
        seconds: t.elapsed().as_secs_f64(),
        warm_start: false,
    })
}

/// The nearest (x, y) to (x0, y0) within `radius` that is feasible at `yaw` (rings of 1 cm), with the
/// distance moved; (x0, y0) itself when feasible.
fn nearest_feasible(
    f: &Feasible,
    x0: f64,
    y0: f64,
    yaw: f64,
    r: f64,
    radius: f64,
) -> Option<(f64, f64, f64)> {
    if f.ok(x0, y0, yaw, r) {
        return Some((x0, y0, 0.0));
    }
    let step = 0.01;
    let rings = (radius / step).ceil() as usize;
    for k in 1..=rings {
        let ring = k as f64 * step;
        let n = ((std::f64::consts::TAU * ring / step).ceil() as usize).max(8);
        for j in 0..n {
            let a = std::f64::consts::TAU * j as f64 / n as f64;
            let (x, y) = (x0 + ring * a.cos(), y0 + ring * a.sin());
            if f.ok(x, y, yaw, r) {
                return Some((x, y, ring));
            }
        }
    }
    None
}
