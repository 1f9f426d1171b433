//! Checks of a map against the kinematics it summarizes:
//! - [`recall`]: end-effector poses of random collision-free configurations fall in reachable bins;
//! - [`precision`]: IK into random reachable bins (a pose within the bin's half-widths) succeeds;
//! - [`beyond_reach`]: poses farther from the shoulder than the arm's reach are unreachable.
//!
//! Each works for the map's own arm and, through [`MirroredMap`], for the other arm.

use super::boxik::{norm2, CellPlanes, CellTarget};
use super::grid::Bin;
use super::map::{CapabilityMap, REP_FACES};
use super::mirror::MirroredMap;
use super::CapmapError;
use crate::geometry::mirror_y;
use crate::kinematics::{fk_all, ArmChain, ArmScratch, CollisionScratch, SelfCollision};
use crate::robot::{Robot, Side};
use nalgebra::{Isometry3, Matrix6xX, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;

/// Outcome of [`recall`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Recall {
    pub poses: u64,
    pub reachable: u64,
    pub fraction: f64,
    /// Configurations drawn to get `poses` collision-free ones.
    pub drawn: u64,
}

/// Query `side` in `map` (directly, or mirrored when the map is of the other arm).
pub(crate) fn reachable_for(map: &CapabilityMap, side: Side, pose: &Isometry3<f64>) -> bool {
    if map.arm() == side {
        map.lookup(pose).reachable()
    } else {
        MirroredMap::new(map).lookup(pose).reachable()
    }
}

/// Of `n` end-effector poses from FK of uniformly random collision-free configurations of `side`
/// (drawn from `seed`), how many fall in reachable bins of `map`.
pub fn recall(map: &CapabilityMap, robot: &Robot, side: Side, n: u64, seed: u64) -> Recall {
    let arm = robot.arm(side);
    let coll = SelfCollision::new(robot, side);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut s = ArmScratch::new(arm);
    let mut cs = CollisionScratch::default();
    let mut q = vec![0.0; arm.dof()];
    let (mut poses, mut hit, mut drawn) = (0u64, 0u64, 0u64);
    while poses < n {
        for (j, qj) in q.iter_mut().enumerate() {
            *qj = rng.random_range(arm.lower[j]..=arm.upper[j]);
        }
        drawn += 1;
        let f = fk_all(arm, &mut s, &q);
        if coll.check(&s, &mut cs) {
            continue;
        }
        poses += 1;
        let ok = if map.arm() == side {
            map.lookup_frame(&f).reachable()
        } else {
            map.lookup(&mirror_y(&f.to_iso())).reachable()
        };
        hit += ok as u64;
    }
    Recall {
        poses,
        reachable: hit,
        fraction: hit as f64 / poses.max(1) as f64,
        drawn,
    }
}

/// Outcome of [`precision`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Precision {
    pub bins: u64,
    pub solved: u64,
    pub fraction: f64,
    /// Of the solved: solved from the bin's representative configuration (first attempt).
    pub from_representative: u64,
    pub position_tolerance: f64,
    pub angle_tolerance: f64,
}

/// The `i`-th reachable bin (voxel-major order), `i < reachable_bin_count()`.
pub fn nth_reachable_bin(map: &CapabilityMap, i: u64) -> Bin {
    // Binary search the voxel by its rank, then walk its orientation bits.
    let n = map.reachable_voxel_count();
    let (mut lo, mut hi) = (0usize, n);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if map.voxel_rank_at(mid) as u64 <= i {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let mut left = i - map.voxel_rank_at(lo) as u64;
    let bits = map.voxel_orientation_bits(lo);
    for (w, &x) in bits.iter().enumerate() {
        let c = x.count_ones() as u64;
        if left < c {
            let mut x = x;
            for _ in 0..left {
                x &= x - 1;
            }
            return Bin {
                voxel: map.compact_voxel(lo),
                orientation: (w * 64) as u32 + x.trailing_zeros(),
            };
        }
        left -= c;
    }
    unreachable!("rank {i} is past the reachable bins")
}

/// For `n` uniformly drawn reachable bins of `map` (its own arm): IK into the bin, i.e. to a pose
/// within the bin's half-widths of its centre (any pose inside the bin is a solution: for a 4-DoF
/// arm the reachable poses form a 4-D set in 6-D, which may cross a bin away from its centre).
/// Damped least squares on the distance to the bin (position per axis beyond the half voxel,
/// approach direction across its Voronoi cell's planes, roll beyond the half roll bin, each less a
/// margin; see `boxik`), seeded by the bin's representative configuration, then the voxel's
/// other representatives, then those of the 26 surrounding voxels, then 1024 random
/// configurations (a 4-DoF arm clips many bins in slivers that few starts lead into: towards the
/// bins' inscribed boxes 48 starts solved 0.927 of H1's and 1024 solved 0.973; towards their exact
/// shapes 1024 solve 1.000), each with its steps clamped at the joint limits and then with them
/// held there; success when an iterate is collision-free and D puts it in the bin.
pub fn precision(map: &CapabilityMap, robot: &Robot, n: u64, seed: u64) -> Precision {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut solver = BinSolver::new(map, robot);
    let total = map.reachable_bin_count();
    for _ in 0..n {
        let b = nth_reachable_bin(map, rng.random_range(0..total));
        solver.solve(b, &mut rng);
    }
    solver.outcome()
}

/// IK into each of `bins` of `map`'s grid for `map`'s arm, as in [`precision`] (the bins need
/// not be reachable in `map`: its representatives of the bin's voxel and the voxels around it
/// seed the search where there are any, then 1024 random starts from `seed`). Tells whether bins
/// one map lacks are reachable all the same, e.g. where two builds disagree. A bin outside the
/// map's grid, or a robot other than the map's, is an error (nothing is solved).
///
/// ```
/// # use trocar::capmap::{build, validate, Bin, BuildOptions, CapmapError, GridParams};
/// # use trocar::robot::{Robot, resolve_robot, Side};
/// # let Ok(path) = resolve_robot("g1") else { return };
/// # let robot = Robot::load(&path).unwrap();
/// # let opts = BuildOptions { grid: GridParams { voxel: 0.1, directions: 12, rolls: 4 }, samples: Some(20_000), ..Default::default() };
/// let (map, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
/// let first = validate::nth_reachable_bin(&map, 0);
/// let out = validate::solve_bins(&map, &robot, &[first], 1).unwrap();
/// assert_eq!((out.bins, out.solved), (1, 1));
/// let beyond = Bin { voxel: map.grid().voxel_count() as u32, orientation: 0 };
/// assert!(matches!(
///     validate::solve_bins(&map, &robot, &[first, beyond], 1),
///     Err(CapmapError::BinOutsideGrid { .. })
/// ));
/// # let Ok(h1) = resolve_robot("h1") else { return };
/// let other = Robot::load(&h1).unwrap();
/// assert!(matches!(
///     validate::solve_bins(&map, &other, &[first], 1),
///     Err(CapmapError::WrongRobot { .. })
/// ));
/// ```
pub fn solve_bins(
    map: &CapabilityMap,
    robot: &Robot,
    bins: &[Bin],
    seed: u64,
) -> Result<Precision, CapmapError> {
    map.check_robot(robot)?;
    let g = map.grid();
    if let Some(&bin) = bins
        .iter()
        .find(|b| b.voxel as usize >= g.voxel_count() || b.orientation as usize >= g.orientations())
    {
        return Err(CapmapError::BinOutsideGrid {
            bin,
            voxels: g.voxel_count(),
            orientations: g.orientations(),
        });
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut solver = BinSolver::new(map, robot);
    for &b in bins {
        solver.solve(b, &mut rng);
    }
    Ok(solver.outcome())
}

/// State of [`precision`] and [`solve_bins`]: the arm, scratch and tallies.
struct BinSolver<'a> {
    map: &'a CapabilityMap,
    arm: &'a ArmChain,
    coll: SelfCollision,
    s: ArmScratch,
    cs: CollisionScratch,
    jac: Matrix6xX<f64>,
    planes: CellPlanes,
    dir_half: f64,
    bins: u64,
    solved: u64,
    from_rep: u64,
}

impl<'a> BinSolver<'a> {
    fn new(map: &'a CapabilityMap, robot: &'a Robot) -> Self {
        let arm = robot.arm(map.arm());
        BinSolver {
            map,
            arm,
            coll: SelfCollision::new(robot, map.arm()),
            s: ArmScratch::new(arm),
            cs: CollisionScratch::default(),
            jac: Matrix6xX::zeros(arm.dof()),
            planes: CellPlanes::new(map.grid().lattice().directions()),
            dir_half: inscribed_radius(map),
            bins: 0,
            solved: 0,
            from_rep: 0,
        }
    }

    /// IK into bin `b` (tallied); random starts from `rng`.
    fn solve(&mut self, b: Bin, rng: &mut Xoshiro256PlusPlus) {
        let (map, arm, g) = (self.map, self.arm, self.map.grid());
        self.bins += 1;
        let target = CellTarget::new(g, &self.planes, b, self.dir_half, 0.95);
        let mut seeds: Vec<Vec<f64>> = Vec::new();
        seeds.extend(map.representative(b));
        if let Some(c) = map.compact_id(b.voxel) {
            seeds.extend((0..REP_FACES).filter_map(|f| map.representative_face(c, f)));
        }
        let reps = seeds.len();
        // Then the representatives of the 26 surrounding voxels for the bin's direction.
        let centre = g.voxel_coords(b.voxel);
        for d in 0..27 {
            let off = [d / 9 - 1, d / 3 % 3 - 1, d % 3 - 1];
            if off == [0, 0, 0] {
                continue;
            }
            let c = [centre[0] + off[0], centre[1] + off[1], centre[2] + off[2]];
            let near = g.voxel_number(c).map(|voxel| Bin {
                voxel,
                orientation: b.orientation,
            });
            seeds.extend(near.and_then(|nb| map.representative(nb)));
        }
        for _ in 0..1024 {
            seeds.push(
                (0..arm.dof())
                    .map(|j| rng.random_range(arm.lower[j]..=arm.upper[j]))
                    .collect(),
            );
        }
        for (k, q0) in seeds.iter().enumerate() {
            let (s, cs, jac) = (&mut self.s, &mut self.cs, &mut self.jac);
            // Clamped steps first, then with the limits held (each solves bins the other
            // misses: at 0.05 m × 50 × 8, 300 bins, G1 0.993 and 0.983, H1-2 0.987 and 1.000).
            if into_bin(arm, &self.coll, s, cs, jac, &target, b, g, q0, false)
                || into_bin(arm, &self.coll, s, cs, jac, &target, b, g, q0, true)
            {
                self.solved += 1;
                self.from_rep += (k == 0 && reps > 0) as u64;
                return;
            }
        }
    }

    fn outcome(&self) -> Precision {
        let (pos_tol, roll_half) = self.map.grid().half_widths();
        Precision {
            bins: self.bins,
            solved: self.solved,
            fraction: self.solved as f64 / self.bins.max(1) as f64,
            from_representative: self.from_rep,
            position_tolerance: pos_tol,
            angle_tolerance: roll_half.min(self.dir_half),
        }
    }
}

/// Box-distance damped least squares from `q0` into bin `b` (steps clamped at the joint limits,
/// or with `hold_limits` held there: see `boxik::Normal::step`): true as soon as an iterate is
/// collision-free and in the bin.
#[allow(clippy::too_many_arguments)]
fn into_bin(
    arm: &ArmChain,
    coll: &SelfCollision,
    s: &mut ArmScratch,
    cs: &mut CollisionScratch,
    jac: &mut Matrix6xX<f64>,
    target: &CellTarget,
    b: Bin,
    g: &super::grid::Grid,
    q0: &[f64],
    hold_limits: bool,
) -> bool {
    let mut q = q0.to_vec();
    let mut lambda = 1e-3;
    let mut last = f64::INFINITY;
    let mut normal = super::boxik::Normal::default();
    for _ in 0..60 {
        let f = fk_all(arm, s, &q);
        if g.discretize_frame(&f) == Some(b) && !coll.check(s, cs) {
            return true;
        }
        let e = target.residual(&f);
        let cost = norm2(&e);
        lambda = if cost < last {
            (lambda * 0.5_f64).max(1e-6)
        } else {
            lambda * 4.0
        };
        last = cost;
        let before = q.clone();
        if !target.step(arm, s, jac, &e, lambda, &mut q, &mut normal, hold_limits) || before == q {
            return false;
        }
    }
    let f = fk_all(arm, s, &q);
    g.discretize_frame(&f) == Some(b) && !coll.check(s, cs)
}

/// Half the smallest angle between two lattice directions (a lower bound of every direction
/// cell's inscribed radius).
pub(crate) fn inscribed_radius(map: &CapabilityMap) -> f64 {
    super::boxik::inscribed_radius(map.grid().lattice().directions())
}

/// A uniformly distributed unit vector (rejection sampling in the unit ball).
pub fn random_unit(rng: &mut impl Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let l: f64 = v.norm();
        if l > 1e-6 && l <= 1.0 {
            return v / l;
        }
    }
}

/// Outcome of [`beyond_reach`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BeyondReach {
    pub poses: u64,
    pub reachable: u64,
    pub reach: f64,
    pub margin: f64,
}

/// `n` random poses (random orientation) at distances in (reach + √3·voxel, reach + 0.5 m) from
/// the shoulder of `side`, reach being the chain's [`crate::kinematics::ArmChain::reach_bound`]
/// (no configuration puts E farther): how many the map calls reachable (must be none). The
/// margin of one voxel diagonal keeps out the voxels that straddle the reach sphere, which hold
/// reachable poses and unreachable ones alike.
pub fn beyond_reach(
    map: &CapabilityMap,
    robot: &Robot,
    side: Side,
    n: u64,
    seed: u64,
) -> BeyondReach {
    let arm = robot.arm(side);
    let shoulder = arm.shoulder();
    let reach = arm.reach_bound();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut hit = 0;
    for _ in 0..n {
        let u = random_unit(&mut rng);
        let margin = 3f64.sqrt() * map.grid().params.voxel;
        let r = reach + margin + rng.random_range(1e-6..0.5);
        let rot = UnitQuaternion::from_scaled_axis(Vector3::new(
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
            rng.random_range(-3.0..3.0),
        ));
        let pose = Isometry3::from_parts((shoulder + u * r).into(), rot);
        hit += reachable_for(map, side, &pose) as u64;
    }
    BeyondReach {
        poses: n,
        reachable: hit,
        reach,
        margin: 3f64.sqrt() * map.grid().params.voxel,
    }
}
