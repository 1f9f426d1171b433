//! Tool FK and RCM inversion (reference Sec. III-C): every candidate is re-verified here from scratch
//! (tool FK, shaft line through the RCM, insertion range, wrist limits) on 10^4 targets per tool.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;
use trocar::geometry::pose_error;
use trocar::task::cone::Cone;
use trocar::task::rcm::{rcm_candidates, RcmCandidate, RcmOptions};
use trocar::task::targets::sample_tip_pose;
use trocar::task::tool::{Tool, ToolKind};
use trocar::task::TaskError;

fn tools() -> (Tool, Tool) {
    (
        Tool::load_named("endoscope").unwrap(),
        Tool::load_named("wristed").unwrap(),
    )
}

/// Independent check of one candidate: FK reproduces the target, the RCM is on the shaft line at an
/// allowed insertion, joints within limits.
fn check(tool: &Tool, target: &Isometry3<f64>, rcm: &Vector3<f64>, c: &RcmCandidate) -> (f64, f64) {
    let fk = c.world_from_t0 * tool.t0_from_tip(&c.joints).unwrap();
    // A roll-free scope reproduces the target rolled by its φ about the viewing axis.
    let target = match (&tool.kind, c.roll) {
        (
            ToolKind::Endoscope {
                roll_free: true, ..
            },
            Some(phi),
        ) => target * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi),
        _ => *target,
    };
    let (dp, da) = pose_error(&fk, &target);
    assert!(dp <= 1e-9 && da <= 1e-9, "FK error {dp:e} m {da:e} rad");
    let p0 = c.world_from_t0.translation.vector;
    let a = c.world_from_t0.rotation * Vector3::x();
    let v = rcm - p0;
    let s = v.dot(&a);
    let off_line = (v - a * s).norm();
    assert!(
        off_line <= tool.eps_rcm,
        "RCM {off_line:e} m off the shaft line"
    );
    assert!(
        off_line <= 1e-9,
        "constructed candidates are exact, got {off_line:e}"
    );
    assert!(
        s >= tool.insertion_range[0] && s <= tool.insertion_range[1],
        "insertion {s}"
    );
    assert!((s - c.insertion).abs() < 1e-9);
    if let ToolKind::Wristed(w) = &tool.kind {
        for i in 0..3 {
            assert!(
                c.joints[i] >= w.lower[i] && c.joints[i] <= w.upper[i],
                "joint {i} = {} outside limits",
                c.joints[i]
            );
        }
    }
    (dp, off_line)
}

#[test]
fn tool_fk_known_poses() {
    let (endo, wristed) = tools();
    let t = endo.t0_from_tip(&[]).unwrap();
    assert!((t.translation.vector - Vector3::new(endo.shaft_length, 0.0, 0.0)).norm() < 1e-15);
    assert!(t.rotation.angle() < 1e-15);
    assert!(matches!(
        endo.t0_from_tip(&[0.1]),
        Err(TaskError::JointCount {
            expected: 0,
            got: 1,
            ..
        })
    ));

    let w = *wristed.wrist().unwrap();
    let l = wristed.shaft_length;
    // Pitch +90° turns the distal links towards -z of t0 (Ry(+90°) x = -z).
    let t = wristed.t0_from_tip(&[FRAC_PI_2, 0.0, 0.0]).unwrap();
    let expect = Vector3::new(l, 0.0, -(w.pitch_to_yaw + w.yaw_to_tip()));
    assert!(
        (t.translation.vector - expect).norm() < 1e-12,
        "{:?}",
        t.translation.vector
    );
    // Yaw +90° turns the last link towards +y.
    let t = wristed.t0_from_tip(&[0.0, FRAC_PI_2, 0.3]).unwrap();
    let expect = Vector3::new(l + w.pitch_to_yaw, w.yaw_to_tip(), 0.0);
    assert!((t.translation.vector - expect).norm() < 1e-12);
    // Roll turns the tip frame about its own x axis without moving it.
    let a = wristed.t0_from_tip(&[0.2, -0.4, 0.0]).unwrap();
    let b = wristed.t0_from_tip(&[0.2, -0.4, 1.0]).unwrap();
    assert!((a.translation.vector - b.translation.vector).norm() < 1e-15);
    assert!(((a.inverse() * b).rotation.angle() - 1.0).abs() < 1e-12);
    assert!(((a.inverse() * b).rotation.axis().unwrap().into_inner() - Vector3::x()).norm() < 1e-9);
    assert!(wristed.t0_from_tip(&[0.0, 0.0]).is_err());
}

/// Draw a uniformly random rotation.
fn random_rotation(rng: &mut impl Rng) -> UnitQuaternion<f64> {
    let q = nalgebra::Quaternion::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    );
    UnitQuaternion::from_quaternion(q)
}

fn test_cone(rcm: Vector3<f64>, tool: &Tool) -> Cone {
    let [lo, hi] = tool.safe_tip_distance();
    let half = 25f64.to_radians();
    Cone::new(
        rcm,
        Vector3::new(0.3, -0.2, -1.0),
        2.0 * half,
        lo + 0.01,
        (hi - 0.01) * half.cos(),
    )
    .unwrap()
}

#[test]
fn ten_thousand_sampled_targets_per_tool_are_inverted_exactly() {
    let (endo, wristed) = tools();
    let rcm = Vector3::new(0.1, -0.05, 1.1);
    let opts = RcmOptions { roll_samples: 12 };
    for tool in [&endo, &wristed] {
        let cone = test_cone(rcm, tool);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let mut hist = vec![0usize; 2 * opts.roll_samples + 1];
        let (mut max_fk, mut max_rcm) = (0.0f64, 0.0f64);
        let (mut gentle, mut gentle_full) = (0, 0);
        for _ in 0..10_000 {
            let target = sample_tip_pose(&cone, tool, &mut rng).unwrap();
            assert!(cone.contains(&target.translation.vector));
            let cands = rcm_candidates(tool, &target, &rcm, &opts);
            hist[cands.len()] += 1;
            for c in &cands {
                let (dp, off) = check(tool, &target, &rcm, c);
                max_fk = max_fk.max(dp);
                max_rcm = max_rcm.max(off);
            }
            match &tool.kind {
                // A held scope's sampled targets have their axis through the RCM: exactly one tool base.
                ToolKind::Endoscope {
                    roll_free: false, ..
                } => assert_eq!(cands.len(), 1),
                // A roll-free scope: one tool base per roll sample, all on the same shaft.
                ToolKind::Endoscope {
                    roll_free: true, ..
                } => assert_eq!(cands.len(), opts.roll_samples),
                ToolKind::Wristed(w) => {
                    // A wrist bent by at most 70° from the line RCM -> yaw axis fits every roll
                    // sample (limits ±80°, the pitch offset tilts the shaft by < 3°).
                    let x = target.rotation * Vector3::x();
                    let p_yaw = target.translation.vector - x * w.yaw_to_tip();
                    let bend = x.angle(&(p_yaw - rcm));
                    if bend <= 70f64.to_radians() {
                        gentle += 1;
                        gentle_full += usize::from(cands.len() == opts.roll_samples);
                    }
                }
            }
        }
        let total: usize = hist.iter().enumerate().map(|(k, n)| k * n).sum();
        eprintln!(
            "{}: 10000 sampled targets, candidates per target histogram {:?} (mean {:.3}), max FK error {:.2e} m, max RCM offset {:.2e} m",
            tool.name,
            hist,
            total as f64 / 10_000.0,
            max_fk,
            max_rcm
        );
        if !tool.is_passive() {
            assert!(
                gentle > 5_000,
                "most sampled wrist bends are moderate ({gentle})"
            );
            assert_eq!(
                gentle, gentle_full,
                "moderately bent targets get one candidate per roll sample"
            );
            assert!(
                hist[0] < 500,
                "few targets lose every roll sample ({})",
                hist[0]
            );
        }
    }
}

#[test]
fn ten_thousand_random_poses_near_the_rcm_only_give_verified_candidates() {
    // Targets not constructed to be feasible: random positions below the RCM, random orientations.
    let (endo, wristed) = tools();
    let rcm = Vector3::new(-0.2, 0.3, 1.0);
    let opts = RcmOptions { roll_samples: 16 };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
    let mut hist = vec![0usize; 2 * opts.roll_samples + 1];
    for _ in 0..10_000 {
        let p = rcm
            + Vector3::new(
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.2..0.2),
                rng.random_range(-0.4..0.0),
            );
        let target = Isometry3::from_parts(Translation3::from(p), random_rotation(&mut rng));
        let cands = rcm_candidates(&wristed, &target, &rcm, &opts);
        hist[cands.len()] += 1;
        for c in &cands {
            check(&wristed, &target, &rcm, c);
        }
        // A random endoscope pose essentially never has its axis through the RCM.
        for c in rcm_candidates(&endo, &target, &rcm, &opts) {
            check(&endo, &target, &rcm, &c);
        }
    }
    eprintln!("wristed: 10000 random poses, candidates per target histogram {hist:?}");
    assert!(
        hist[0] > 1000,
        "random orientations include many out of the wrist's reach"
    );
    assert!(hist[0] < 10_000, "and many within it");
}

#[test]
fn generating_tool_base_is_recovered_up_to_the_roll_step() {
    let (_, wristed) = tools();
    let w = *wristed.wrist().unwrap();
    let rcm = Vector3::new(0.0, 0.0, 1.0);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let roll_samples = 720;
    for _ in 0..200 {
        // A valid configuration: a shaft through the RCM, an insertion, wrist joints inside the limits.
        let dir = Unit::new_normalize(Vector3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            -1.0,
        ));
        let roll = UnitQuaternion::from_axis_angle(&dir, rng.random_range(0.0..2.0 * PI));
        let rot = roll * UnitQuaternion::rotation_between(&Vector3::x(), &dir).unwrap();
        let s = rng.random_range(0.15..0.35);
        let t0 = Isometry3::from_parts(Translation3::from(rcm - dir.into_inner() * s), rot);
        let q: Vec<f64> = (0..3)
            .map(|i| rng.random_range(w.lower[i] * 0.8..w.upper[i] * 0.8))
            .collect();
        let target = t0 * wristed.t0_from_tip(&q).unwrap();
        let cands = rcm_candidates(&wristed, &target, &rcm, &RcmOptions { roll_samples });
        let best = cands
            .iter()
            .map(|c| pose_error(&c.world_from_t0, &t0))
            .fold((f64::INFINITY, f64::INFINITY), |a, b| {
                if b.1 < a.1 {
                    b
                } else {
                    a
                }
            });
        // Roll step 0.5°; the tool base rotation and position follow within a step.
        assert!(
            best.1 < 0.6f64.to_radians(),
            "closest candidate rotation differs by {} rad",
            best.1
        );
        assert!(
            best.0 < 0.6f64.to_radians() * 0.5,
            "closest candidate position differs by {} m",
            best.0
        );
    }
}

#[test]
fn targets_outside_the_tools_reach_give_no_candidate() {
    let (endo, wristed) = tools();
    let rcm = Vector3::new(0.0, 0.0, 1.0);
    let opts = RcmOptions::default();
    let down = UnitQuaternion::from_euler_angles(0.0, FRAC_PI_2, 0.0); // x -> -z
    let up = UnitQuaternion::from_euler_angles(0.0, -FRAC_PI_2, 0.0); // x -> +z
    let at =
        |z: f64, r: UnitQuaternion<f64>| Isometry3::from_parts(Translation3::new(0.0, 0.0, z), r);

    // Reachable references: 20 cm below the RCM, pointing away from it.
    assert_eq!(
        rcm_candidates(&endo, &at(0.8, down), &rcm, &opts).len(),
        opts.roll_samples
    );
    assert_eq!(
        rcm_candidates(&wristed, &at(0.8, down), &rcm, &opts).len(),
        opts.roll_samples
    );

    // Wrist turned back towards the RCM: 180° of bend, beyond pitch/yaw ±80°.
    assert!(rcm_candidates(&wristed, &at(0.8, up), &rcm, &opts).is_empty());
    // Lateral at 90° to the shaft with the yaw joint straight below: beyond the limits too.
    let sideways = UnitQuaternion::identity();
    assert!(rcm_candidates(
        &wristed,
        &at(0.8, sideways),
        &rcm,
        &RcmOptions { roll_samples: 360 }
    )
    .is_empty());
    // Too deep: the pitch axis would be beyond L - s_min below the RCM.
    let too_deep = 1.0 - (wristed.shaft_end_depth()[1] + wristed.wrist().unwrap().reach() + 0.01);
    assert!(rcm_candidates(&wristed, &at(too_deep, down), &rcm, &opts).is_empty());
    let too_deep = 1.0 - (endo.shaft_end_depth()[1] + 0.01);
    assert!(rcm_candidates(&endo, &at(too_deep, down), &rcm, &opts).is_empty());
    // Too shallow: the tool base would be closer than s_min... i.e. the tip above L - s_max depth.
    let shallow = 1.0 - (endo.shaft_end_depth()[0] - 0.01);
    assert!(rcm_candidates(&endo, &at(shallow, down), &rcm, &opts).is_empty());
    // Endoscope axis missing the RCM by 1 mm (> eps_rcm) / by a tenth of eps_rcm.
    let miss = Isometry3::from_parts(Translation3::new(0.001, 0.0, 0.8), down);
    assert!(rcm_candidates(&endo, &miss, &rcm, &opts).is_empty());
    let near = Isometry3::from_parts(Translation3::new(endo.eps_rcm * 0.1, 0.0, 0.8), down);
    assert_eq!(
        rcm_candidates(&endo, &near, &rcm, &opts).len(),
        opts.roll_samples
    );
    // No roll samples: no candidate for the wristed tool.
    assert!(rcm_candidates(
        &wristed,
        &at(0.8, down),
        &rcm,
        &RcmOptions { roll_samples: 0 }
    )
    .is_empty());
}

#[test]
fn tool_file_errors_name_the_file_and_field() {
    let path = Path::new("/virtual/tools/bad.yaml");
    let good =
        std::fs::read_to_string(trocar::task::tool::tools_dir().join("wristed.yaml")).unwrap();
    let scope =
        std::fs::read_to_string(trocar::task::tool::tools_dir().join("endoscope.yaml")).unwrap();
    assert!(scope.contains("roll_free: true"));
    let cases: Vec<(String, &str)> = vec![
        (
            good.replace(
                "insertion_range: [0.08, 0.40]",
                "insertion_range: [0.40, 0.08]",
            ),
            "insertion_range",
        ),
        (
            good.replace("shaft_length: 0.45", "shaft_length: .nan"),
            "shaft_length",
        ),
        (good.replace("eps_rcm: 1.0e-4", "eps_rcm: -1.0"), "eps_rcm"),
        (
            good.replace("pitch_to_yaw: 0.009", "pitch_to_yaw: -0.009"),
            "wrist.pitch_to_yaw",
        ),
        (
            good.replace("pitch: [-80.0, 80.0]", "pitch: [80.0, -80.0]"),
            "wrist.limits_deg.pitch",
        ),
        (
            good.replace("yaw: [-80.0, 80.0]", "yaw: [-80.0, .nan]"),
            "wrist.limits_deg.yaw",
        ),
        (good.replace("kind: wristed", "kind: endoscope"), "wrist"),
        (
            good.replace("kind: wristed", "kind: laser"),
            "unknown variant",
        ),
        (
            good.replace("  roll_to_tip: 0.012", ""),
            "missing field `roll_to_tip`",
        ),
        (good.replace("eps_rcm:", "eps_rmc:"), "unknown field"),
        ("name: [".to_string(), "invalid YAML"),
        (format!("{good}roll_free: true\n"), "roll_free"),
        (
            scope.replace("view_angle_deg: 0.0", "view_angle_deg: 30.0"),
            "only a 0° scope can roll freely",
        ),
    ];
    for (text, field) in cases {
        let err = Tool::from_yaml(&text, path).unwrap_err().to_string();
        assert!(err.contains("/virtual/tools/bad.yaml"), "{err}");
        assert!(err.contains(field), "expected '{field}' in: {err}");
    }
    let err = Tool::load_named("scalpel").unwrap_err().to_string();
    assert!(
        err.contains("unknown tool 'scalpel'")
            && err.contains("endoscope")
            && err.contains("wristed"),
        "{err}"
    );
}

/// A roll-free 0° scope: every roll sample gives a tool base on the same shaft whose tip is the target's
/// position and viewing axis, rolled by φ about it; with `roll_free: false` only the sampled roll.
#[test]
fn roll_free_endoscope_candidates_are_the_rolls_about_the_shaft() {
    let scope = Tool::load_named("endoscope").unwrap();
    assert!(matches!(
        scope.kind,
        ToolKind::Endoscope {
            roll_free: true,
            ..
        }
    ));
    let rcm = Vector3::new(0.1, -0.05, 1.0);
    let dir = Vector3::new(0.3, 0.2, -1.0).normalize();
    let tip_p = rcm + dir * 0.15;
    let rot = UnitQuaternion::rotation_between(&Vector3::x(), &dir).unwrap()
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.7);
    let tip = Isometry3::from_parts(Translation3::from(tip_p), rot);
    let opts = RcmOptions { roll_samples: 12 };
    let cands = rcm_candidates(&scope, &tip, &rcm, &opts);
    assert_eq!(cands.len(), 12);
    let t0_tip = scope.t0_from_tip(&[]).unwrap();
    let mut rolls = Vec::new();
    for c in &cands {
        let back = c.world_from_t0 * t0_tip;
        assert!((back.translation.vector - tip_p).norm() < 1e-12);
        assert!((back.rotation * Vector3::x() - dir).norm() < 1e-12);
        assert!(c.rcm_error < 1e-12 && (c.insertion - (scope.shaft_length - 0.15)).abs() < 1e-12);
        // The roll relative to the target's tip frame is the sample's φ.
        let rel = tip.rotation.inverse() * back.rotation;
        let phi = c.roll.unwrap();
        assert!(rel.angle_to(&UnitQuaternion::from_axis_angle(&Vector3::x_axis(), phi)) < 1e-9);
        rolls.push(phi);
    }
    rolls.dedup();
    assert_eq!(rolls.len(), 12);
    // No roll samples: the target's own roll only (as for a held scope).
    let own = rcm_candidates(&scope, &tip, &rcm, &RcmOptions { roll_samples: 0 });
    assert_eq!(own.len(), 1);
    assert!(pose_error(&(own[0].world_from_t0 * t0_tip), &tip).0 < 1e-12);
    let mut held = scope.clone();
    held.kind = ToolKind::Endoscope {
        view_angle: 0.0,
        roll_free: false,
    };
    let one = rcm_candidates(&held, &tip, &rcm, &opts);
    assert_eq!(one.len(), 1);
    assert!(pose_error(&(one[0].world_from_t0 * t0_tip), &tip).0 < 1e-12);
}
