//! Capability maps of the project's robots at reduced scale (coarse grids): recall, IK precision,
//! nothing beyond reach, mirror vs. a directly built right-arm map (both built to convergence),
//! and the redundancy gap between H1 (4 DoF) and G1 (7 DoF). Skips robots not present.

mod capmap_common;

use capmap_common::project_robot;
use std::collections::HashSet;
use trocar::capmap::mirror::BinCoords;
use trocar::capmap::{
    build, compare, validate, BuildOptions, BuildReport, CapabilityMap, Frontier, GridParams,
    MirroredMap,
};
use trocar::robot::{Robot, Side};

fn coarse(samples: u64) -> BuildOptions {
    BuildOptions {
        grid: GridParams {
            voxel: 0.05,
            directions: 50,
            rolls: 8,
        },
        samples: Some(samples),
        ..Default::default()
    }
}

/// The coarse grid built to convergence, the completion's options changed by `tweak`.
fn converging(tweak: impl FnOnce(&mut Frontier)) -> BuildOptions {
    let mut o = BuildOptions {
        samples: None,
        ..coarse(0)
    };
    tweak(
        o.frontier
            .as_mut()
            .expect("the completion is on by default"),
    );
    o
}

/// The left arm's coarse build to convergence with the default options, built once per robot for
/// the tests that need it.
fn converged(name: &str, robot: &Robot) -> BuildReport {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    type Slot = Arc<OnceLock<BuildReport>>;
    static BUILT: OnceLock<Mutex<HashMap<String, Slot>>> = OnceLock::new();
    let slot = BUILT
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .entry(name.to_string())
        .or_default()
        .clone();
    slot.get_or_init(|| {
        build(robot, Side::Left, &converging(|_| {}), &|_| {})
            .unwrap()
            .1
    })
    .clone()
}

fn map(robot: &Robot, side: Side, o: &BuildOptions) -> CapabilityMap {
    let (m, r) = build(robot, side, o, &|_| {}).unwrap();
    assert_eq!(r.outside_box, 0, "the build box must hold every pose");
    m
}

#[test]
fn recall_precision_and_reach() {
    // Precision target 0.95 for all three; held here at 0.99. Regression: with 48 random IK
    // starts H1 (4 DoF) was at 0.927 — bins its 4-D pose set only clips are hard to enter — and
    // rose with more starts (256: 0.950, 1024: 0.973), so the misses were the IK's search, not the
    // map. Likewise H1-2 was at 0.987 with clamped steps only; a second try from each start with
    // the limits held gives G1 0.997, H1 1.000, H1-2 1.000.
    for name in ["g1", "h1", "h1_2"] {
        let robot = project_robot(name);
        let m = map(&robot, Side::Left, &coarse(4_000_000));
        let recall = validate::recall(&m, &robot, Side::Left, 100_000, 0xabc);
        let mirrored = validate::recall(&m, &robot, Side::Right, 20_000, 0xabd);
        let precision = validate::precision(&m, &robot, 300, 0xabe);
        let beyond = validate::beyond_reach(&m, &robot, Side::Left, 5_000, 0xabf);
        eprintln!(
            "{name}: recall {:.4}, mirrored recall {:.4}, precision {:.3}, beyond reach {}/{}",
            recall.fraction, mirrored.fraction, precision.fraction, beyond.reachable, beyond.poses
        );
        assert!(recall.fraction >= 0.99, "{name}: recall {recall:?}");
        assert!(
            mirrored.fraction >= 0.99,
            "{name}: mirrored recall {mirrored:?}"
        );
        assert!(
            precision.fraction >= 0.99,
            "{name}: precision {precision:?}"
        );
        assert_eq!(beyond.reachable, 0, "{name}: {beyond:?}");
    }
}

/// Both maps built to convergence (default rule, completion phase) at a coarse grid from
/// independent draws: the mirrored left map and the direct right map agree on G1 0.9528 (0.9465
/// before the completion aimed at the bins' exact shapes) of the bins either calls reachable (the
/// 0.99 target holds with common draws: the next test). Kinematics and
/// collision model are mirror-symmetric (0.06 % of collision verdicts differ); the gap is that
/// each converged build still misses ~2–3 % of rare bins, different ones per build: two left-arm
/// builds with different seeds agree no better (0.9520). For 87 % of the bins one build has and
/// the other lacks, even the nearest of the other's seeds of its neighbour bins lies ≥ 0.2 rad
/// (max joint difference) from the configuration that found it: another part of joint space. So the
/// test holds the mirror to that noise floor (a wrong reflection of directions or rolls would fall
/// far below it), and to the absolute figure. Then IK judges the bins where the two disagree: the
/// right arm reaches the bins only the mirror has as often as those only the direct build has
/// (which a right-arm configuration did reach), so with the bins both have, ≥ 99.4 % of the
/// mirrored map's bins are confirmed reachable by the right arm.
#[test]
fn mirrored_left_map_agrees_with_a_right_map() {
    // (H1 at 0.1 m × 20 × 4 gives 0.979 in 2 minutes; not run here.)
    let robot = project_robot("g1");
    let o = BuildOptions {
        samples: None,
        ..coarse(0)
    };
    let (left, lr) = build(&robot, Side::Left, &o, &|_| {}).unwrap();
    let (right, rr) = build(&robot, Side::Right, &o, &|_| {}).unwrap();
    let other_seed = BuildOptions {
        seed: o.seed ^ 0x9e37,
        ..o.clone()
    };
    let (left2, lr2) = build(&robot, Side::Left, &other_seed, &|_| {}).unwrap();
    assert!(
        lr.converged && rr.converged && lr2.converged,
        "{lr:?} {rr:?} {lr2:?}"
    );
    let jaccard = |a: &HashSet<BinCoords>, b: &HashSet<BinCoords>| {
        a.intersection(b).count() as f64 / a.union(b).count() as f64
    };
    let mirrored: HashSet<_> = MirroredMap::new(&left)
        .reachable_bins()
        .map(|(c, _)| c)
        .collect();
    let coords = |m: &CapabilityMap| -> HashSet<_> {
        m.reachable_bins().map(|(b, _)| m.bin_coords(b)).collect()
    };
    let direct = coords(&right);
    let agree = jaccard(&mirrored, &direct);
    let noise = jaccard(&coords(&left), &coords(&left2));
    eprintln!(
        "g1 mirror: {} mirrored, {} direct, agreement {agree:.4}; two left seeds agree {noise:.4}",
        mirrored.len(),
        direct.len()
    );
    assert!(agree >= 0.94, "agreement {agree}");
    assert!(
        agree >= noise - 0.01,
        "mirror {agree} below the seed-to-seed agreement {noise}"
    );

    // Where the two disagree, IK decides. The bins only the direct map has were reached by a
    // collision-free right-arm configuration: how often IK finds such a rare bin calibrates it.
    // The bins only the mirror has must be found by right-arm IK as often (a wrong reflection
    // would claim bins the right arm cannot reach), and the mirror images of the direct map's
    // own bins by left-arm IK as often (the arms are mirror images). Measured: 164, 155 and 162
    // of 200; the IK misses about a fifth of bins this rare, which its starts seldom lead into.
    let spread = |mut d: Vec<BinCoords>| -> Vec<BinCoords> {
        d.sort();
        let step = (d.len() / 200).max(1);
        d.into_iter().step_by(step).take(200).collect()
    };
    let claimed = spread(mirrored.difference(&direct).copied().collect());
    let missed = spread(direct.difference(&mirrored).copied().collect());
    // (A map's box is cropped to its reachable voxels: a bin outside it counts as not reached.)
    let solved = |m: &CapabilityMap, bins: &[BinCoords], seed: u64| -> f64 {
        let inside: Vec<_> = bins.iter().filter_map(|&c| m.bin_at(c)).collect();
        validate::solve_bins(m, &robot, &inside, seed)
            .unwrap()
            .solved as f64
            / bins.len() as f64
    };
    let mirror_images: Vec<_> = missed.iter().map(|&c| left.mirror_coords(c)).collect();
    let calibration = solved(&right, &missed, 0x50);
    let only_mirror = solved(&right, &claimed, 0x51);
    let left_images = solved(&left, &mirror_images, 0x52);
    // Of the mirrored map's bins, those the direct map has or right-arm IK confirms (a lower
    // bound: IK misses some reachable bins).
    let both = mirrored.intersection(&direct).count();
    let sound =
        (both as f64 + only_mirror * (mirrored.len() - both) as f64) / mirrored.len() as f64;
    eprintln!(
        "g1 mirror: IK reaches {calibration:.3} of the right bins only the direct map has, \
         {only_mirror:.3} of those only the mirror has, and (left arm) {left_images:.3} of the \
         mirror images of the first; mirrored bins confirmed {sound:.4}"
    );
    assert!(
        calibration >= 0.5,
        "IK into known reachable bins: {calibration}"
    );
    assert!(
        only_mirror >= calibration - 0.1 && left_images >= calibration - 0.1,
        "calibration {calibration}, mirror-only {only_mirror}, left images {left_images}"
    );
    assert!(sound >= 0.99, "confirmed {sound}");
}

/// Common random numbers: the right arm built from the mirror images of the left arm's draws
/// (same seed, `mirrored_draws`; its completion then takes seeds and neighbours in their mirror
/// images' order). Sampling noise cancels, and the mirrored left map must agree with the direct
/// right map on ≥ 99 % of the bins either calls reachable. Measured: 0.9987 with uniform sampling
/// alone (the reference's method; 0.9988 with the random sampler), and 0.9926 built to convergence
/// (0.982 while the completion took the right arm's seeds in its own bin order; 0.953 with
/// independent draws). What differs is G1's own asymmetry (its shoulders are mirror images to
/// 10 µm) and floating point at bin edges, which the completion's flood fill spreads a little.
/// Controls: the left map unreflected, and reflected but with its roll bins kept (a plausible
/// bug), must not agree.
#[test]
fn mirrored_left_map_agrees_with_a_right_map_from_mirrored_draws() {
    let robot = project_robot("g1");
    let coords = |m: &CapabilityMap| -> HashSet<BinCoords> {
        m.reachable_bins().map(|(b, _)| m.bin_coords(b)).collect()
    };
    let jaccard = |a: &HashSet<BinCoords>, b: &HashSet<BinCoords>| {
        a.intersection(b).count() as f64 / a.union(b).count() as f64
    };
    let target = 0.99;
    for (what, o) in [
        (
            "uniform",
            BuildOptions {
                frontier: None,
                ..coarse(4_000_000)
            },
        ),
        (
            "uniform, random sampler",
            BuildOptions {
                sampler: trocar::capmap::Sampler::Random,
                frontier: None,
                ..coarse(2_000_000)
            },
        ),
        (
            "converged",
            BuildOptions {
                samples: None,
                ..coarse(0)
            },
        ),
    ] {
        let left = map(&robot, Side::Left, &o);
        let mirrored_draws = BuildOptions {
            mirrored_draws: true,
            ..o.clone()
        };
        let (right, rr) = build(&robot, Side::Right, &mirrored_draws, &|_| {}).unwrap();
        assert!(right.meta().mirrored_draws && !left.meta().mirrored_draws);
        let mirrored: HashSet<_> = MirroredMap::new(&left)
            .reachable_bins()
            .map(|(c, _)| c)
            .collect();
        let direct = coords(&right);
        let agree = jaccard(&mirrored, &direct);
        // The library's comparison (bin lookups, not sets) must give the same figure.
        let g = compare::agreement(&left, &right).unwrap();
        assert!(g.mirrored && g.first == mirrored.len() as u64 && g.second == direct.len() as u64);
        assert!((g.jaccard - agree).abs() < 1e-12, "{g:?} against {agree}");
        // Controls: the right map against the left map unreflected, and against a reflection
        // that keeps the roll bin (a plausible bug).
        let unreflected = jaccard(&coords(&left), &direct);
        let roll_kept: HashSet<_> = mirrored
            .iter()
            .map(|c| {
                let m = left.mirror_coords(*c);
                BinCoords { roll: m.roll, ..*c }
            })
            .collect();
        let wrong_roll = jaccard(&roll_kept, &direct);
        eprintln!(
            "g1 mirror, common draws, {what}: {} mirrored, {} direct ({} samples), agreement \
             {agree:.5}; unreflected {unreflected:.3}, rolls unmirrored {wrong_roll:.3}",
            mirrored.len(),
            direct.len(),
            rr.samples
        );
        assert!(
            agree >= target,
            "{what}: agreement {agree} (target {target})"
        );
        assert!(
            unreflected < 0.9 && wrong_roll < 0.9,
            "{what}: the controls {unreflected} and {wrong_roll} must not agree"
        );
    }
}

/// Regression (completion capped at two attempts per bin, aiming at 70 % of the box): the
/// doubling after the completion phase still found 2–5 % more bins, so builds took 3–4 stages.
/// Now the phase leaves under 1 % to the next doubling of all configurations evaluated.
/// Regression for H1 (4 DoF): with the completion aiming at the bins' inscribed boxes (direction
/// within the cell's inscribed radius) each doubling still added 2.2–2.6 %: 99 % of the bins it
/// found lay in the direction cells' corners, which that target excludes; aiming at the exact
/// cells it adds 0.3 %.
#[test]
fn completion_leaves_under_one_percent_to_the_next_doubling() {
    for name in ["g1", "h1", "h1_2"] {
        let robot = project_robot(name);
        let r = converged(name, &robot);
        let growth: Vec<f64> = r
            .convergence
            .windows(2)
            .map(|w| w[1].reachable_bins as f64 / w[0].reachable_bins as f64 - 1.0)
            .collect();
        eprintln!("{name}: growth per doubling {growth:?}");
        assert!(r.converged, "{name}: {r:?}");
        // The checkpoint that ran the completion first, then exactly one doubling after it.
        let from = r.frontier_from.expect("the completion phase ran");
        let k = r
            .convergence
            .iter()
            .position(|p| p.uniform_samples >= from)
            .unwrap();
        assert_eq!(
            r.convergence.len(),
            k + 2,
            "{name}: growth per doubling {growth:?}"
        );
    }
}

#[test]
fn h1_has_far_fewer_orientations_per_voxel_than_g1() {
    let (g1, h1) = (project_robot("g1"), project_robot("h1"));
    let o = coarse(8_000_000);
    let g = map(&g1, Side::Left, &o).stats(None);
    let h = map(&h1, Side::Left, &o).stats(None);
    eprintln!(
        "mean orientations per voxel: g1 {:.1}, h1 {:.1}",
        g.mean_orientations_per_voxel, h.mean_orientations_per_voxel
    );
    assert!(h.mean_orientations_per_voxel * 3.0 < g.mean_orientations_per_voxel);
}

/// Why the completion skips the diagonal rolls by default: with them (the rolls beside the
/// matching roll at each neighbour direction) it evaluates far more configurations for a fraction
/// of a percent more bins, since the flood reaches most of them through a direction step and a
/// roll step. Both builds converge.
#[test]
fn diagonal_rolls_cost_many_configurations_for_few_bins() {
    let robot = project_robot("h1_2");
    // Face only is the default (the same build as the convergence test's).
    assert!(BuildOptions::default()
        .frontier
        .is_some_and(|fr| !fr.diagonal_rolls));
    let face = converged("h1_2", &robot);
    let o = converging(|fr| fr.diagonal_rolls = true);
    let (_, diagonal) = build(&robot, Side::Left, &o, &|_| {}).unwrap();
    for (r, what) in [(&face, "face only"), (&diagonal, "diagonal rolls")] {
        assert!(r.converged, "{what}: {r:?}");
    }
    let ratio = face.frontier_samples as f64 / diagonal.frontier_samples as f64;
    let bins = face.reachable_bins as f64 / diagonal.reachable_bins as f64;
    eprintln!(
        "completion configurations {} vs {} ({ratio:.3}), bins {} vs {} ({bins:.4})",
        face.frontier_samples,
        diagonal.frontier_samples,
        face.reachable_bins,
        diagonal.reachable_bins
    );
    assert!(ratio < 0.75, "{ratio}");
    assert!(bins > 0.99, "{bins}");
}

/// Holding joints at their limits (instead of clamping them) in the completion's steps reaches
/// bins the clamped steps miss: H1-2's coarse map gains 2.4 % bins (1 982 215 → 2 029 745 at
/// 0.05 m × 50 × 8) and loses no voxel. Both builds converge; the option is off by default.
#[test]
fn holding_limits_reaches_bins_clamping_misses() {
    let robot = project_robot("h1_2");
    assert!(BuildOptions::default()
        .frontier
        .is_some_and(|fr| !fr.hold_limits));
    let clamped = converged("h1_2", &robot);
    let o = converging(|fr| fr.hold_limits = true);
    let (map, held) = build(&robot, Side::Left, &o, &|_| {}).unwrap();
    assert!(held.converged && clamped.converged, "{held:?}");
    assert!(map.meta().frontier.as_ref().is_some_and(|f| f.hold_limits));
    let bins = held.reachable_bins as f64 / clamped.reachable_bins as f64;
    eprintln!(
        "bins {} held vs {} clamped ({bins:.4}), voxels {} vs {}, completion configurations {} vs {}",
        held.reachable_bins,
        clamped.reachable_bins,
        held.reachable_voxels,
        clamped.reachable_voxels,
        held.frontier_samples,
        clamped.frontier_samples
    );
    assert!(bins > 1.015, "{bins}");
    assert!(held.reachable_voxels >= clamped.reachable_voxels);
}
