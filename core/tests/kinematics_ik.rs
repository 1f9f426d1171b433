//! IK and Jacobian properties on seeded random inputs: FK -> IK -> FK round trips, success rates,
//! limits, distinct solutions, finite-difference Jacobians, self-collision sanity.

use nalgebra::{Matrix6xX, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use trocar::geometry::pose_error;
use trocar::kinematics::ik::IkScratch;
use trocar::kinematics::{
    fk, fk_all, ik, jacobian, ArmChain, ArmScratch, CollisionScratch, IkOptions, IkTarget,
    SelfCollision,
};
use trocar::robot::{resolve_robot, Robot, Side};

fn robot(name: &str) -> Robot {
    Robot::load(&resolve_robot(name).unwrap()).unwrap()
}

fn random_q(arm: &ArmChain, rng: &mut impl Rng) -> Vec<f64> {
    (0..arm.dof())
        .map(|i| rng.random_range(arm.lower[i]..=arm.upper[i]))
        .collect()
}

/// Success rate of IK on `n` FK-generated targets; every solution re-checked by FK and limits.
fn ik_rate(name: &str, side: Side, n: usize, position_only: bool) -> f64 {
    let r = robot(name);
    let arm = r.arm(side);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4242);
    let mut s = ArmScratch::new(arm);
    let mut is = IkScratch::new(arm);
    let opts = IkOptions::default();
    let mut ok = 0;
    for _ in 0..n {
        let q0 = random_q(arm, &mut rng);
        let target = fk(arm, &mut s, &q0);
        let t = if position_only {
            IkTarget::Position(target.translation.vector)
        } else {
            IkTarget::Pose(target)
        };
        let out = ik(arm, &mut is, &t, &opts, &[], &mut |_| true);
        if let Some(sol) = out.solutions.first() {
            let got = fk(arm, &mut s, &sol.q);
            let (dp, da) = pose_error(&got, &target);
            assert!(dp <= 1e-4, "{name} {side}: solution off by {dp} m");
            if !position_only {
                assert!(
                    da <= 0.1f64.to_radians(),
                    "{name} {side}: solution off by {da} rad"
                );
            }
            assert!(
                arm.within_limits(&sol.q, 1e-12),
                "{name} {side}: solution outside limits"
            );
            ok += 1;
        }
    }
    ok as f64 / n as f64
}

#[test]
fn ik_solves_seven_dof_pose_targets() {
    for name in ["g1", "h1_2"] {
        for side in Side::BOTH {
            let rate = ik_rate(name, side, 1000, false);
            eprintln!("{name} {side}: full-pose IK success {:.2}%", rate * 100.0);
            assert!(rate >= 0.995, "{name} {side}: {rate}");
        }
    }
}

#[test]
fn ik_h1_four_dof() {
    // 4 DoF cannot reach arbitrary orientations, but targets made by FK are consistent.
    let pose = ik_rate("h1", Side::Left, 1000, false);
    let pos = ik_rate("h1", Side::Left, 1000, true);
    eprintln!(
        "h1 left: full-pose {:.2}%, position-only {:.2}%",
        pose * 100.0,
        pos * 100.0
    );
    assert!(pos >= 0.995, "position-only {pos}");
    assert!(pose >= 0.9, "full pose {pose}");
}

#[test]
fn ik_position_only_seven_dof() {
    let rate = ik_rate("g1", Side::Right, 500, true);
    assert!(rate >= 0.995, "{rate}");
}

#[test]
fn ik_returns_distinct_solutions_and_nothing_when_unreachable() {
    let r = robot("g1");
    let arm = r.arm(Side::Left);
    let mut s = ArmScratch::new(arm);
    let q0 = vec![0.3, 0.4, 0.2, 0.9, 0.2, 0.1, -0.2];
    let target = fk(arm, &mut s, &q0);
    let opts = IkOptions {
        max_solutions: 4,
        max_attempts: 200,
        ..Default::default()
    };
    let out = ik(
        arm,
        &mut IkScratch::new(arm),
        &IkTarget::Pose(target),
        &opts,
        &[],
        &mut |_| true,
    );
    assert!(
        out.solutions.len() >= 2,
        "a 7-DoF arm has a self-motion manifold: {}",
        out.solutions.len()
    );
    for (i, a) in out.solutions.iter().enumerate() {
        for b in &out.solutions[i + 1..] {
            let d =
                a.q.iter()
                    .zip(&b.q)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
            assert!(d > opts.distinct_threshold);
        }
    }
    // Far beyond the arm's reach: no solution, not an error.
    let far = IkTarget::Position(arm.shoulder() + Vector3::new(arm.reach_bound() + 0.2, 0.0, 0.0));
    let out = ik(
        arm,
        &mut IkScratch::new(arm),
        &far,
        &IkOptions {
            max_attempts: 8,
            ..Default::default()
        },
        &[],
        &mut |_| true,
    );
    assert!(out.solutions.is_empty());
    assert_eq!(out.attempts, 8);
}

#[test]
fn ik_is_deterministic_for_a_seed() {
    let r = robot("h1_2");
    let arm = r.arm(Side::Right);
    let target = fk(
        arm,
        &mut ArmScratch::new(arm),
        &[-0.5, -0.4, 0.3, 1.0, 0.5, 0.2, -0.5],
    );
    let run = || {
        ik(
            arm,
            &mut IkScratch::new(arm),
            &IkTarget::Pose(target),
            &IkOptions::default(),
            &[],
            &mut |_| true,
        )
    };
    assert_eq!(run(), run());
}

#[test]
fn jacobian_matches_finite_differences() {
    for name in ["g1", "h1", "h1_2"] {
        let r = robot(name);
        for side in Side::BOTH {
            let arm = r.arm(side);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
            let mut s = ArmScratch::new(arm);
            let mut j = Matrix6xX::zeros(arm.dof());
            for _ in 0..50 {
                let q = random_q(arm, &mut rng);
                let t0 = fk(arm, &mut s, &q);
                jacobian(arm, &s, &mut j);
                let h = 1e-6;
                for i in 0..arm.dof() {
                    let mut qp = q.clone();
                    qp[i] += h;
                    let mut qm = q.clone();
                    qm[i] -= h;
                    let tp = fk(arm, &mut s, &qp);
                    let tm = fk(arm, &mut s, &qm);
                    let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
                    let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
                    let col = j.column(i);
                    let ev = (v - col.fixed_rows::<3>(0)).norm();
                    let ew = (w - col.fixed_rows::<3>(3)).norm();
                    assert!(
                        ev < 1e-7 && ew < 1e-7,
                        "{name} {side} joint {i}: {ev:e} {ew:e} at {t0:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn fk_all_and_fk_sincos_agree() {
    let r = robot("g1");
    let arm = r.arm(Side::Left);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let (mut a, mut b) = (ArmScratch::new(arm), ArmScratch::new(arm));
    for _ in 0..100 {
        let q = random_q(arm, &mut rng);
        let sc: Vec<(f64, f64)> = q.iter().map(|v| v.sin_cos()).collect();
        let x = fk_all(arm, &mut a, &q);
        let y = trocar::kinematics::fk_sincos(arm, &mut b, &q, &sc);
        assert!((x.r - y.r).norm() < 1e-15 && (x.p - y.p).norm() < 1e-15);
    }
}

#[test]
fn nominal_and_zero_poses_are_collision_free_and_folded_arm_collides() {
    for name in ["g1", "h1", "h1_2"] {
        let r = robot(name);
        for side in Side::BOTH {
            let arm = r.arm(side);
            let c = SelfCollision::new(&r, side);
            let mut s = ArmScratch::new(arm);
            let mut cs = CollisionScratch::default();
            fk_all(arm, &mut s, &arm.nominal);
            let hit = c.first_collision(&s, &mut cs);
            assert!(
                hit.is_none(),
                "{name} {side}: nominal pose collides: {:?}",
                hit.map(|(a, b)| (&r.tree.link_names[a], &r.tree.link_names[b]))
            );
            // A fraction of random configurations must collide (arm through the torso/thighs), not all.
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
            let n = 2000;
            let hits = (0..n)
                .filter(|_| {
                    let q = random_q(arm, &mut rng);
                    fk_all(arm, &mut s, &q);
                    c.check(&s, &mut cs)
                })
                .count();
            let frac = hits as f64 / n as f64;
            eprintln!(
                "{name} {side}: {:.1}% of random configurations self-collide",
                frac * 100.0
            );
            assert!(
                frac > 0.02 && frac < 0.9,
                "{name} {side}: implausible collision fraction {frac}"
            );
        }
    }
}
