//! An independent **position-only bound** of the worst port's reach over all admissible stances:
//! what no placement method can beat under the stance model, whatever its search.
//!
//! A target counts when some of its RCM-compliant tool-base positions is reachable by the arm's
//! end effector within the joint limits (position-only IK; orientation, self-collision and the
//! other robot ignored), within the mount's fixed offset `|t*|` (the mount's orientation is free,
//! so E may lie anywhere on that sphere around t0). No capability map is used.
//!
//! Per humanoid, stances are the admissible bases of a fine grid (planar step, yaw step, table
//! heights; [`BaseGrid`] under the same stance rule as the planners) and the bound is the best,
//! over stances, of the worst of the humanoid's ports. The search is exact over the grid by
//! branch and bound:
//! 1. each stance gets a cheap upper bound: the share of targets with a tool-base position within
//!    the arm's reach bound of its shoulder ([`crate::kinematics::ArmChain::reach_bound`]);
//! 2. stances are verified by IK in decreasing order of that bound, each stopped as soon as it
//!    cannot beat the best so far, until the next stance's upper bound cannot beat the best (then
//!    the figure is proven over the grid: `proven`) or `max_stances` were verified (then the bound
//!    reported is the larger of the best and the next upper bound).
//!
//! The procedure's bound is the worst humanoid's (the humanoids' spacing is ignored, so it is an
//! upper bound of the joint problem); with open ports, the best over the assignments.
//!
//! ```
//! use trocar::placement::bound::BoundOptions;
//! let o = BoundOptions::default();
//! assert!(o.validate().is_ok());
//! let bad = BoundOptions { step: f64::NAN, ..o };
//! assert!(bad.validate().unwrap_err().to_string().contains("bound.step"));
//! ```

use super::base_grid::{BaseGrid, BaseGridOptions};
use super::targets::{PortTargets, TaskTargets};
use super::PlacementError;
use crate::kinematics::ik::IkScratch;
use crate::kinematics::{ik, ArmChain, IkOptions, IkTarget};
use crate::robot::{Robot, Side};
use crate::task::base_region::{BasePose, BaseRegion, Rect2, StanceRule};
use crate::task::procedure::{Assignment, Procedure};
use nalgebra::{Isometry3, Vector2, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Resolution and budgets of the bound.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BoundOptions {
    /// Planar step of the stance grid (m).
    pub step: f64,
    /// Yaw step (deg).
    pub yaw_step_deg: f64,
    /// Table-height step (m).
    pub height_step: f64,
    /// Position-only IK starts per tool-base candidate.
    pub ik_starts: usize,
    /// Stances verified by IK at most per humanoid.
    pub max_stances: usize,
    /// Stance rule (as the planners'): the 3D body, or the floor footprint.
    pub stance: StanceRule,
}

impl Default for BoundOptions {
    fn default() -> Self {
        BoundOptions {
            step: 0.02,
            yaw_step_deg: 5.0,
            height_step: 0.04,
            ik_starts: 6,
            max_stances: 3000,
            stance: StanceRule::Body,
        }
    }
}

impl BoundOptions {
    /// Checks the ranges (the grid's, and budgets in [1, 10⁶]).
    pub fn validate(&self) -> Result<(), PlacementError> {
        self.grid().validate().map_err(|e| match e {
            PlacementError::Options { field, message } => {
                PlacementError::options(field.replace("grid.", "bound."), message)
            }
            e => e,
        })?;
        for (field, v) in [
            ("bound.ik_starts", self.ik_starts),
            ("bound.max_stances", self.max_stances),
        ] {
            if !(1..=1_000_000).contains(&v) {
                return Err(PlacementError::options(
                    field,
                    format!("{v} is outside [1, 1000000]"),
                ));
            }
        }
        Ok(())
    }

    /// Options from YAML (or JSON), checked.
    pub fn from_yaml(text: &str) -> Result<BoundOptions, PlacementError> {
        let o: BoundOptions = crate::yaml::from_str(text)
            .map_err(|e| PlacementError::options("config", e.to_string()))?;
        o.validate()?;
        Ok(o)
    }

    fn grid(&self) -> BaseGridOptions {
        BaseGridOptions {
            step: self.step,
            yaw_step_deg: self.yaw_step_deg,
            height_step: self.height_step,
        }
    }
}

/// One port's position-only reach at its humanoid's best stance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PortBound {
    pub port: usize,
    pub arm: Side,
    pub reach: f64,
}

/// The bound of one humanoid: its best stance by the worst of its ports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HumanoidBound {
    pub humanoid: usize,
    pub robot: String,
    /// The bound of the worst port over every admissible stance of the grid.
    pub worst: f64,
    /// The stance that reaches `worst` (None when no stance reaches anything).
    pub base: Option<BasePose>,
    pub table_height: f64,
    pub ports: Vec<PortBound>,
    /// Admissible stances of the grid, and those verified by IK.
    pub stances: usize,
    pub verified: usize,
    /// Whether `worst` is the exact maximum over the grid (false: the budget ran out first and
    /// `worst` is the larger of the best found and the next stance's cheap bound).
    pub proven: bool,
}

/// The bound of one assignment of ports to arms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Bound {
    /// (port id, humanoid, arm).
    pub assignment: Assignment,
    pub humanoids: Vec<HumanoidBound>,
    /// The worst humanoid's bound.
    pub worst: f64,
}

/// The bound of `procedure` with `robots[h]` as humanoid h, on `targets` (sampled at the
/// procedure's default height): the best assignment first, then the others.
pub fn position_bound(
    procedure: &Procedure,
    robots: &[&Robot],
    targets: &TaskTargets,
    opts: &BoundOptions,
) -> Result<Vec<Bound>, PlacementError> {
    opts.validate()?;
    let identical = robots.windows(2).all(|w| w[0].name() == w[1].name());
    let mut out = Vec::new();
    for assignment in procedure.assignments(robots.len(), identical)? {
        let task = targets.reassigned(&assignment);
        let humanoids = robots
            .iter()
            .enumerate()
            .map(|(h, robot)| humanoid_bound(procedure, h, robot, &task, opts))
            .collect::<Result<Vec<_>, _>>()?;
        let worst = humanoids.iter().map(|b| b.worst).fold(1.0, f64::min);
        out.push(Bound {
            assignment,
            humanoids,
            worst,
        });
    }
    out.sort_by(|a, b| b.worst.total_cmp(&a.worst));
    Ok(out)
}

/// What one arm's test needs.
struct ArmPorts<'a> {
    side: Side,
    chain: &'a ArmChain,
    port: &'a PortTargets,
    /// Per target: centre and radius of its tool-base positions (at h0).
    spheres: Vec<(Vector3<f64>, f64)>,
}

/// The arms of humanoid `h` that hold a port of `task`.
fn arm_ports<'a>(robot: &'a Robot, task: &'a TaskTargets, h: usize) -> Vec<ArmPorts<'a>> {
    Side::BOTH
        .into_iter()
        .filter_map(|side| {
            let port = task.arm_port(h, side)?;
            Some(ArmPorts {
                side,
                chain: robot.arm(side),
                port,
                spheres: port
                    .targets
                    .iter()
                    .map(|t| sphere(&t.world_from_t0))
                    .collect(),
            })
        })
        .collect()
}

/// The admissible stances of the bound's grid around `arms`' targets.
fn stance_grid(
    procedure: &Procedure,
    robot: &Robot,
    h0: f64,
    arms: &[ArmPorts],
    offset: f64,
    opts: &BoundOptions,
) -> Result<BaseGrid, PlacementError> {
    let cfg = &robot.config;
    let region = BaseRegion::for_robot(procedure, h0, cfg)?;
    let region = match opts.stance {
        StanceRule::Body => region.with_body(robot, procedure),
        StanceRule::Footprint => region,
    };
    let window = window(arms, offset, opts.step).unwrap_or(region.room);
    BaseGrid::for_robot(&region, window, procedure, cfg, &opts.grid())
}

fn humanoid_bound(
    procedure: &Procedure,
    h: usize,
    robot: &Robot,
    task: &TaskTargets,
    opts: &BoundOptions,
) -> Result<HumanoidBound, PlacementError> {
    let arms = arm_ports(robot, task, h);
    let offset = Vector3::from(robot.config.tool_mount.translation).norm();
    let grid = stance_grid(procedure, robot, task.h0, &arms, offset, opts)?;
    let stances = cheap_bounds(&grid, &arms, task.h0, offset);
    let search = Search {
        arms: &arms,
        h0: task.h0,
        offset,
        opts,
    };
    let (best, verified, next) = search.run(&grid, &stances);
    let worst = best.as_ref().map_or(0.0, |b| b.worst).max(next);
    Ok(HumanoidBound {
        humanoid: h,
        robot: robot.name().to_string(),
        worst,
        base: best.as_ref().map(|b| b.base),
        table_height: best.as_ref().map_or(f64::NAN, |b| b.table_height),
        ports: best.map(|b| b.ports).unwrap_or_default(),
        stances: stances.len(),
        verified,
        proven: next <= 0.0,
    })
}

/// Centre and radius of a set of tool-base positions.
fn sphere(world_from_t0: &[Isometry3<f64>]) -> (Vector3<f64>, f64) {
    if world_from_t0.is_empty() {
        return (Vector3::zeros(), f64::NAN);
    }
    let n = world_from_t0.len() as f64;
    let c = world_from_t0
        .iter()
        .map(|t| t.translation.vector)
        .sum::<Vector3<f64>>()
        / n;
    let r = world_from_t0
        .iter()
        .map(|t| (t.translation.vector - c).norm())
        .fold(0.0, f64::max);
    (c, r)
}

/// The floor around the targets where a shoulder can be within reach (m).
fn window(arms: &[ArmPorts], offset: f64, step: f64) -> Option<Rect2> {
    let mut lo = Vector2::repeat(f64::INFINITY);
    let mut hi = Vector2::repeat(f64::NEG_INFINITY);
    for a in arms {
        let r = a.chain.reach_bound() + a.chain.shoulder().xy().norm() + offset + step;
        for (c, rho) in &a.spheres {
            if rho.is_finite() {
                lo = lo.inf(&(c.xy() - Vector2::repeat(r + rho)));
                hi = hi.sup(&(c.xy() + Vector2::repeat(r + rho)));
            }
        }
    }
    (lo.x.is_finite() && hi.x > lo.x).then_some(Rect2 { min: lo, max: hi })
}

/// An admissible stance: base bin and table-height index, with its cheap upper bound.
#[derive(Debug, Clone, Copy)]
struct Stance {
    m: usize,
    table: usize,
    upper: f64,
}

/// Every admissible stance with the share of targets whose tool bases can be within the reach
/// bound of the shoulder (the worst of the humanoid's ports), best first.
fn cheap_bounds(grid: &BaseGrid, arms: &[ArmPorts], h0: f64, offset: f64) -> Vec<Stance> {
    let mut out: Vec<Stance> = (0..grid.len())
        .into_par_iter()
        .flat_map_iter(|m| {
            (0..grid.table_heights.len())
                .filter(move |&i| grid.admits(m, i))
                .map(move |i| {
                    let h = grid.table_heights[i];
                    let w = grid.base_pose(m, h).world_from_base();
                    let upper = arms
                        .iter()
                        .map(|a| {
                            let s = w * nalgebra::Point3::from(a.chain.shoulder());
                            let reach = a.chain.reach_bound() + offset;
                            let shift = Vector3::new(0.0, 0.0, h - h0);
                            let n = a
                                .spheres
                                .iter()
                                .filter(|(c, rho)| (c + shift - s.coords).norm() <= reach + rho)
                                .count();
                            n as f64 / a.spheres.len().max(1) as f64
                        })
                        .fold(1.0, f64::min);
                    Stance { m, table: i, upper }
                })
        })
        .collect();
    out.sort_by(|a, b| b.upper.total_cmp(&a.upper).then(a.m.cmp(&b.m)));
    out
}

/// The best verified stance so far.
struct Best {
    worst: f64,
    base: BasePose,
    table_height: f64,
    ports: Vec<PortBound>,
}

struct Search<'a> {
    arms: &'a [ArmPorts<'a>],
    h0: f64,
    offset: f64,
    opts: &'a BoundOptions,
}

impl Search<'_> {
    /// Branch and bound over `stances` (best cheap bound first): the best stance, how many were
    /// verified, and the cheap bound of the first stance not verified that could still beat the
    /// best (0 when none could).
    fn run(&self, grid: &BaseGrid, stances: &[Stance]) -> (Option<Best>, usize, f64) {
        let mut best: Option<Best> = None;
        let mut verified = 0;
        for s in stances {
            let floor = best.as_ref().map_or(0.0, |b| b.worst);
            if s.upper <= floor {
                return (best, verified, 0.0);
            }
            if verified == self.opts.max_stances {
                return (best, verified, s.upper);
            }
            verified += 1;
            let h = grid.table_heights[s.table];
            let base = grid.base_pose(s.m, h);
            if let Some(ports) = self.verify(&base, h, floor) {
                let worst = ports.iter().map(|p| p.reach).fold(1.0, f64::min);
                if worst > floor {
                    best = Some(Best {
                        worst,
                        base,
                        table_height: h,
                        ports,
                    });
                }
            }
        }
        (best, verified, 0.0)
    }

    /// Position-only reach of each port at `base` with the table at `h`; None as soon as some
    /// port cannot beat `floor` (a negative `floor`: every target is verified).
    fn verify(&self, base: &BasePose, h: f64, floor: f64) -> Option<Vec<PortBound>> {
        let base_from_world = base.world_from_base().inverse();
        let shift = Vector3::new(0.0, 0.0, h - self.h0);
        let mut out = Vec::new();
        for a in self.arms {
            let n = a.port.targets.len();
            // The port cannot beat `floor` once this many targets are missed (never, below 0).
            let misses_allowed = if floor < 0.0 {
                n + 1
            } else {
                n - ((floor * n as f64).floor() as usize).min(n)
            };
            let (mut reached, mut missed) = (0usize, 0usize);
            for chunk in a.port.targets.chunks(64) {
                let hits = chunk
                    .par_iter()
                    .enumerate()
                    .map_init(
                        || IkScratch::new(a.chain),
                        |scratch, (k, t)| {
                            let poses: Vec<Vector3<f64>> = t
                                .world_from_t0
                                .iter()
                                .map(|w| {
                                    base_from_world
                                        .transform_point(&(w.translation.vector + shift).into())
                                        .coords
                                })
                                .collect();
                            self.reachable(a.chain, scratch, &poses, (reached + missed + k) as u64)
                        },
                    )
                    .filter(|&hit| hit)
                    .count();
                reached += hits;
                missed += chunk.len() - hits;
                if missed >= misses_allowed {
                    return None;
                }
            }
            out.push(PortBound {
                port: a.port.port,
                arm: a.side,
                reach: reached as f64 / n.max(1) as f64,
            });
        }
        Some(out)
    }

    /// Whether E can reach within `offset` (plus 1 mm) of one of `base_from_t0` positions.
    fn reachable(
        &self,
        chain: &ArmChain,
        scratch: &mut IkScratch,
        base_from_t0: &[Vector3<f64>],
        seed: u64,
    ) -> bool {
        let s = chain.shoulder();
        let reach = chain.reach_bound() + self.offset;
        let opts = IkOptions {
            max_attempts: self.opts.ik_starts,
            max_iterations: 60,
            position_tolerance: 1e-3 + self.offset,
            seed: seed ^ 0xb0_07d5,
            ..IkOptions::default()
        };
        base_from_t0.iter().any(|p| {
            (p - s).norm() <= reach
                && !ik(
                    chain,
                    scratch,
                    &IkTarget::Position(*p),
                    &opts,
                    &[],
                    &mut |_| true,
                )
                .solutions
                .is_empty()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::placement::targets::{ConeTargets, TargetGenerator};
    use crate::robot::resolve_robot;

    fn coarse() -> BoundOptions {
        BoundOptions {
            step: 0.1,
            yaw_step_deg: 30.0,
            height_step: 0.2,
            ..BoundOptions::default()
        }
    }

    /// The branch and bound finds the same best stance figure as verifying every stance in full.
    #[test]
    fn branch_and_bound_agrees_with_the_exhaustive_search() {
        let robot = Robot::load(&resolve_robot("g1").unwrap()).unwrap();
        let procedure = Procedure::load_named("cholecystectomy").unwrap();
        let task = ConeTargets::default().generate(&procedure, 24, 5).unwrap();
        let opts = coarse();
        for h in 0..2 {
            let b = humanoid_bound(&procedure, h, &robot, &task, &opts).unwrap();
            assert!(b.proven && b.verified < b.stances, "{b:?}");
            // Exhaustive: every stance verified with no early stop.
            let arms = arm_ports(&robot, &task, h);
            let grid = stance_grid(&procedure, &robot, task.h0, &arms, 0.0, &opts).unwrap();
            let stances = cheap_bounds(&grid, &arms, task.h0, 0.0);
            assert_eq!(stances.len(), b.stances);
            let search = Search {
                arms: &arms,
                h0: task.h0,
                offset: 0.0,
                opts: &opts,
            };
            let mut best: f64 = 0.0;
            for s in &stances {
                let th = grid.table_heights[s.table];
                let ports = search.verify(&grid.base_pose(s.m, th), th, -1.0).unwrap();
                let worst = ports.iter().map(|p| p.reach).fold(1.0, f64::min);
                // The cheap bound is an upper bound of the verified figure.
                assert!(worst <= s.upper + 1e-12, "{worst} > {}", s.upper);
                best = best.max(worst);
            }
            assert!(best > 0.25, "humanoid {h}: {best}");
            assert!((best - b.worst).abs() < 1e-12, "{best} vs {}", b.worst);
        }
    }
}
