//! Warm start of the every-port method: when a port moves by a few centimetres in the operating
//! room, the humanoids' stance and mounts must follow while people wait. A goal with the same
//! robots, procedure and table as a previous plan starts from that plan ([`WarmStart`]) instead of
//! scanning every base cell and table height:
//!
//! 1. the previous port assignment is kept; the table heights searched are the previous one and
//!    its grid neighbours, the base cells those within a window around each previous base;
//! 2. the cold plan's stages run on that small region: the coarse scan ranks the heights (the
//!    previous one always kept), the map search shortlists bases (the previous base among its
//!    starts), and the previous base with its previous mounts joins the shortlist;
//! 3. the candidates are IK-scored on the optimization sample, combined (spacing, arms apart) and
//!    polished by IK-scored compass moves, as in the cold plan.
//!
//! When the result's worst port falls more than [`WARM_SLACK`] below the previous plan's (the
//! moved ports may call for another stance), no warm plan is returned and the caller plans cold.

use super::{combo_key, Scored, Search, Starts};
use crate::placement::exact::Candidate;
use crate::placement::method::{Placement, PlanOptions, Problem};
use crate::placement::mount::Mount;
use crate::placement::setup::{setups_in, trace};
use crate::placement::PlacementError;
use crate::robot::Side;
use crate::task::base_region::{BasePose, Rect2};
use crate::task::procedure::{Assignment, Procedure};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How far the warm plan's worst port may fall below the previous plan's before a cold plan is
/// made instead (fraction of the optimization targets).
pub const WARM_SLACK: f64 = 0.01;

/// Half-width of the floor window searched around each previous base (m).
const WINDOW: f64 = 0.3;

/// One humanoid of a previous plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmHumanoid {
    pub robot: String,
    pub base: BasePose,
    /// Left and right mount.
    pub mounts: [Mount; 2],
    /// (port id, arm) it held.
    pub ports: Vec<(usize, Side)>,
    /// Its worst port's IK-verified reach on the optimization sample, when the plan gave it.
    pub worst: Option<f64>,
}

/// What a re-plan starts from: a previous plan of the same robots, procedure and table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmStart {
    pub table_height: f64,
    pub humanoids: Vec<WarmHumanoid>,
}

impl WarmStart {
    /// The warm start of a feasible plan (None for an infeasible one).
    pub fn from_placement(p: &Placement) -> Option<WarmStart> {
        p.feasible().then(|| WarmStart {
            table_height: p.table_height,
            humanoids: p
                .humanoids
                .iter()
                .map(|h| WarmHumanoid {
                    robot: h.robot.clone(),
                    base: h.base,
                    mounts: h.mounts,
                    ports: h.ports.clone(),
                    worst: h.score,
                })
                .collect(),
        })
    }

    /// The port assignment it holds, when it is one of `assignments` (the procedure's) and its
    /// robots are `robots`.
    pub(crate) fn assignment(
        &self,
        robots: &[&str],
        assignments: &[Assignment],
    ) -> Option<Assignment> {
        let same_robots = self.humanoids.len() == robots.len()
            && self
                .humanoids
                .iter()
                .zip(robots)
                .all(|(h, r)| h.robot == *r);
        if !same_robots {
            return None;
        }
        let mut mine: Assignment = self
            .humanoids
            .iter()
            .enumerate()
            .flat_map(|(hi, h)| h.ports.iter().map(move |&(id, side)| (id, hi, side)))
            .collect();
        mine.sort_by_key(|a| a.0);
        assignments
            .iter()
            .find(|a| {
                let mut a = (*a).clone();
                a.sort_by_key(|x| x.0);
                a == mine
            })
            .cloned()
    }

    /// The worst port of the previous plan over its humanoids (None when a humanoid lacks it).
    fn worst(&self) -> Option<f64> {
        self.humanoids
            .iter()
            .map(|h| h.worst)
            .try_fold(f64::INFINITY, |m, w| w.map(|w| m.min(w)))
    }
}

/// Table heights searched by a warm start: the grid heights nearest to the previous one, and one
/// step either side.
const HEIGHT_REACH: usize = 1;

/// Of those, the heights whose shortlists are searched (the best by the coarse scan; the previous
/// height is always among them).
const WARM_HEIGHTS: usize = 2;

/// Local-grid and pattern-search starts of the warm map search (at most).
const WARM_STARTS: usize = 2;

/// Optimization targets per port in the warm map search's objective (at most).
const WARM_MAP_TARGETS: usize = 150;

/// The warm plan of `problem` (on the warm start's assignment), or None when the warm start does
/// not fit it (table height outside the table's range, a base outside S_B) or falls short of the
/// previous plan (see the module docs): plan cold then.
pub(crate) fn plan_warm(
    problem: &Problem,
    opts: &PlanOptions,
    warm: &WarmStart,
    t: Instant,
) -> Result<Option<Placement>, PlacementError> {
    if !table_admits(problem.procedure, warm.table_height) {
        return Ok(None);
    }
    let windows: Vec<Rect2> = warm
        .humanoids
        .iter()
        .map(|w| Rect2 {
            min: Vector2::new(w.base.x - WINDOW, w.base.y - WINDOW),
            max: Vector2::new(w.base.x + WINDOW, w.base.y + WINDOW),
        })
        .collect();
    let setups = setups_in(problem, opts, Some(&windows))?;
    trace("warm setups", &t);
    // A lighter map search than the cold plan's: the region is small and the start is good.
    let mut light = opts.clone();
    light.exact.fine_starts = light.exact.fine_starts.min(WARM_STARTS);
    light.exact.refine_starts = light.exact.refine_starts.min(WARM_STARTS);
    light.every_port.map_targets = light.every_port.map_targets.min(WARM_MAP_TARGETS);
    let search = Search::new(problem, &setups, &light);
    let heights = &setups[0].grid.table_heights;
    let Some(i0) = (0..heights.len()).min_by(|&a, &b| {
        (heights[a] - warm.table_height)
            .abs()
            .total_cmp(&(heights[b] - warm.table_height).abs())
    }) else {
        return Ok(None);
    };
    let near = i0.saturating_sub(HEIGHT_REACH)..(i0 + HEIGHT_REACH + 1).min(heights.len());
    let mut scanned: Vec<(f64, usize, Vec<Starts>)> = near
        .map(|i| {
            let (score, starts) = search.height_scan(i);
            (if i == i0 { f64::INFINITY } else { score }, i, starts)
        })
        .collect();
    scanned.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    trace("warm height scan", &t);
    let mut best: Option<(f64, Vec<Scored>)> = None;
    for (_, i, mut starts) in scanned.into_iter().take(WARM_HEIGHTS) {
        if opts.cancel.is_set() {
            break;
        }
        let h = heights[i];
        let mut per: Vec<Vec<Scored>> = Vec::new();
        for (hi, w) in warm.humanoids.iter().enumerate() {
            starts[hi].push((w.base.x, w.base.y, w.base.yaw));
            let mut scored = search.shortlist(hi, h, &starts[hi]);
            if i == i0 {
                scored.extend(search.previous(hi, w, h));
            }
            per.push(scored);
        }
        if per.iter().any(std::vec::Vec::is_empty) {
            continue;
        }
        search.keep_best(&mut best, &per, h);
    }
    trace("warm shortlists", &t);
    let Some((h, mut combo)) = best else {
        return Ok(None);
    };
    if !opts.cancel.is_set() {
        search.polish(&mut combo, h);
    }
    trace("warm polish", &t);
    if let Some(prev) = warm.worst() {
        if combo_key(&combo).0 < prev - WARM_SLACK {
            return Ok(None);
        }
    }
    let mut out = search.placement(&combo, h, t);
    out.warm_start = true;
    Ok(Some(out))
}

/// Whether `h` is within the procedure's table height range.
fn table_admits(p: &Procedure, h: f64) -> bool {
    h.is_finite() && p.world_from_table(h).is_ok()
}

impl Search<'_> {
    /// Humanoid `hi`'s previous base with its previous mounts, IK-scored at table height `h`
    /// (none when S_B no longer admits it or a mount is not in the set).
    fn previous(&self, hi: usize, w: &WarmHumanoid, h: f64) -> Option<Scored> {
        let hm = &self.humanoids[hi];
        let set = &hm.setup.mounts;
        let b = w.base;
        let r = b.z - h;
        if !self.feasible(hi, h, &[]).ok(b.x, b.y, b.yaw, r) {
            return None;
        }
        let index = |m: &Mount| set.mounts.iter().position(|s| same_mount(s, m));
        let mounts = [index(&w.mounts[0])?, index(&w.mounts[1])?];
        let cand = Candidate {
            mounts,
            ..hm.objective.evaluate(b.x, b.y, b.yaw, r)
        };
        Some(self.score(hi, cand, h))
    }
}

fn same_mount(a: &Mount, b: &Mount) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() < 1e-9;
    close(a.roll, b.roll)
        && close(a.pitch, b.pitch)
        && close(a.yaw, b.yaw)
        && a.translation
            .iter()
            .zip(&b.translation)
            .all(|(x, y)| close(*x, *y))
}
