//! The reference's score matrices: the efficient vote equals the plain triple loop over (i, j, k);
//! pooled votes approximate it; decode_bimanual picks the argmax.

mod placement_common;

use placement_common::{model, targets};
use proptest::prelude::*;
use trocar::placement::base_grid::{BaseGrid, BaseGridOptions};
use trocar::placement::decode::decode_bimanual;
use trocar::placement::mount::{MountOptions, MountSet};
use trocar::placement::vote::{
    vote, vote_plain, vote_with, voters, RunTable, ScoreMatrix, VoteInput, Weighting,
};
use trocar::robot::{resolve_robot, Side};
use trocar::task::base_region::BaseRegion;
use trocar::task::procedure::Procedure;

struct Setup {
    model: std::sync::Arc<trocar::placement::RobotModel>,
    poses: Vec<nalgebra::Isometry3<f64>>,
    weights: Vec<u32>,
    grid: BaseGrid,
    mounts: MountSet,
    h0: f64,
}

fn setup(port_id: usize) -> Setup {
    let m = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 6, 3);
    let port = t.port(port_id).unwrap();
    let (poses, weights) = voters(port, Weighting::Targets, 3);
    let region = BaseRegion::for_robot(&p, t.h0, &m.robot.config).unwrap();
    let window = trocar::task::base_region::Rect2 {
        min: nalgebra::Vector2::new(-1.5, -1.5),
        max: nalgebra::Vector2::new(1.5, 1.5),
    };
    let opts = BaseGridOptions {
        step: 0.1,
        yaw_step_deg: 30.0,
        height_step: 0.1,
    };
    let grid = BaseGrid::for_robot(&region, window, &p, &m.robot.config, &opts).unwrap();
    let mounts = MountSet::new(
        &MountOptions {
            range_deg: 30.0,
            step_deg: 30.0,
            rolls_deg: vec![0.0],
        },
        [0.0; 3],
    )
    .unwrap();
    Setup {
        model: m,
        poses,
        weights,
        grid,
        mounts,
        h0: t.h0,
    }
}

impl Setup {
    fn input(&self, side: Side) -> VoteInput<'_> {
        VoteInput {
            arm: self.model.arm(side),
            world_from_t0: &self.poses,
            weights: &self.weights,
            h0: self.h0,
            mounts: &self.mounts,
            grid: &self.grid,
        }
    }
}

#[test]
fn efficient_vote_equals_the_plain_triple_loop() {
    // Port 1 is held by a right arm (answered through the mirrored left map), port 2 by a left arm.
    for (side, port) in [(Side::Right, 1), (Side::Left, 2)] {
        let s = setup(port);
        let input = s.input(side);
        let fast = vote(&input);
        let plain = vote_plain(&input);
        assert!(fast.total() > 0, "{side}: no votes at all");
        assert_eq!(fast, plain, "{side}: efficient and plain H differ");
    }
}

#[test]
fn pooled_votes_approximate_the_exact_ones() {
    let s = setup(1);
    let input = s.input(Side::Right);
    let exact = vote(&input);
    let pooled = vote_with(&input, &RunTable::new(&s.model.arm(Side::Right).map, 2));
    // Pooling keeps the votes (each pooled voxel votes its voxel count) up to those moved across
    // the borders of the window and of the height range (12 cm pooled voxels here: coarse).
    let (a, b) = (exact.total() as f64, pooled.total() as f64);
    assert!((a - b).abs() <= 0.25 * a, "{a} vs {b}");
    // The two agree on where the votes are: the row maxima correlate, and the exact H's best base
    // bin is among the best of the pooled H.
    let row_max = |h: &ScoreMatrix, m: usize| h.row(m).iter().max().copied().unwrap_or(0) as f64;
    let xs: Vec<f64> = (0..exact.n_b).map(|m| row_max(&exact, m)).collect();
    let ys: Vec<f64> = (0..pooled.n_b).map(|m| row_max(&pooled, m)).collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mx, my) = (mean(&xs), mean(&ys));
    let cov: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let vx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    let vy: f64 = ys.iter().map(|y| (y - my).powi(2)).sum();
    let corr = cov / (vx * vy).sqrt();
    assert!(corr > 0.8, "correlation {corr}");
    let best = (0..xs.len())
        .max_by(|&a, &b| xs[a].total_cmp(&xs[b]))
        .unwrap();
    let better = ys.iter().filter(|&&y| y > ys[best]).count() as f64;
    let voted = ys.iter().filter(|&&y| y > 0.0).count() as f64;
    assert!(
        better <= 0.2 * voted,
        "exact best bin ranks {better} of {voted} in the pooled H"
    );
}

fn brute(hl: &ScoreMatrix, hr: &ScoreMatrix) -> u64 {
    let mut best = 0;
    for m in 0..hl.n_b {
        for nl in 0..hl.n_ori {
            for nr in 0..hr.n_ori {
                best = best.max(hl.get(m, nl) as u64 + hr.get(m, nr) as u64);
            }
        }
    }
    best
}

proptest! {
    #[test]
    fn decode_picks_the_argmax(n_b in 1usize..12, n_ori in 1usize..6, seed in any::<u64>()) {
        let mut x = seed | 1;
        let mut next = || { x ^= x << 13; x ^= x >> 7; x ^= x << 17; (x % 50) as u32 };
        let hl = ScoreMatrix { n_b, n_ori, data: (0..n_b * n_ori).map(|_| next()).collect() };
        let hr = ScoreMatrix { n_b, n_ori, data: (0..n_b * n_ori).map(|_| next()).collect() };
        let (m, nl, nr, score) = decode_bimanual(&hl, &hr);
        prop_assert_eq!(score, brute(&hl, &hr));
        prop_assert_eq!(score, hl.get(m, nl) as u64 + hr.get(m, nr) as u64);
    }
}

/// The mirrored arm gets the stored arm's representative configurations as IK seeds, reflected
/// joint by joint: each lands in the voxel it represents. Regression: G1's arms, mirror images
/// only to 10 µm, were not recognised as such, and its right arm got no map seeds at all.
#[test]
fn mirrored_arm_gets_reflected_seeds() {
    use trocar::kinematics::{fk_all, ArmScratch};
    for name in ["g1", "h1", "h1_2"] {
        let m = model(name);
        let right = &m.arms[1];
        assert!(right.mirrored, "{name}");
        let chain = m.robot.arm(Side::Right);
        let mut s = ArmScratch::new(chain);
        let (mut seeds, mut inside) = (0, 0);
        for c in (0..right.map.reachable_voxel_count()).step_by(7).take(200) {
            for q in right.voxel_representatives(c) {
                seeds += 1;
                let f = fk_all(chain, &mut s, &q);
                inside += (right.compact_voxel(&f.p) == Some(c)) as usize;
            }
        }
        eprintln!("{name}: {inside} of {seeds} reflected seeds in their voxel");
        assert!(seeds >= 200, "{name}: {seeds} seeds");
        // (Representatives are quantized to 16 bits per joint: a few land a hair outside.)
        assert!(
            inside as f64 >= 0.95 * seeds as f64,
            "{name}: {inside}/{seeds}"
        );
    }
}

/// Placement refuses a capability map of another robot, naming both.
#[test]
fn a_map_of_another_robot_is_refused() {
    let path = resolve_robot("h1").unwrap();
    let g1 = model("g1");
    let h1 = std::sync::Arc::new(trocar::robot::Robot::load(&path).unwrap());
    let e = trocar::placement::RobotModel::new(h1, g1.arms[0].map.clone())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("capability map of robot 'h1'") && e.contains("of robot 'g1'"),
        "{e}"
    );
}
