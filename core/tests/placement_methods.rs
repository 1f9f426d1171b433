//! The methods end to end on small maps: the heuristic formula against a hand computation, the exact
//! method at least as good as the vote methods on the exact objective, determinism, and outcomes.

mod placement_common;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use placement_common::{model, small_opts, targets};
use trocar::placement::heuristic::heuristic_formula;
use trocar::placement::method::{exact_objective, plan, Method, PlanOptions, Problem};
use trocar::task::procedure::Procedure;

#[test]
fn heuristic_formula_matches_a_hand_computation() {
    // Left tool bases at (0.2, -0.1, 1.0) and (0.4, -0.1, 1.2), both pointing down-forward along
    // (1, 0, -1)/√2; right tool base at (0.3, 0.3, 1.1) pointing along +y.
    let down_fwd = UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_4, 0.0);
    let along_y = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let l = [
        Isometry3::from_parts(Translation3::new(0.2, -0.1, 1.0), down_fwd),
        Isometry3::from_parts(Translation3::new(0.4, -0.1, 1.2), down_fwd),
    ];
    let r = [Isometry3::from_parts(
        Translation3::new(0.3, 0.3, 1.1),
        along_y,
    )];
    let c = Vector3::new(0.25, 0.2, 0.3);
    let (p, psi) = heuristic_formula(&l, &r, &c).unwrap();
    // p_m = ½((0.3, −0.1, 1.1) + (0.3, 0.3, 1.1)) = (0.3, 0.1, 1.1).
    // ā = ((2/√2, 0, −2/√2) + (0, 1, 0)) / 3 = (0.4714, 0.3333, −0.4714); ψ = atan2(1/3, 0.4714).
    let (ax, ay) = (2.0 / 2f64.sqrt() / 3.0, 1.0 / 3.0);
    let h = (ax * ax + ay * ay).sqrt();
    assert!((psi - ay.atan2(ax)).abs() < 1e-12);
    let want = Vector3::new(0.3 - 0.25 * ax / h, 0.1 - 0.25 * ay / h, 1.1 - 0.3);
    assert!((p - want).norm() < 1e-12, "{p} vs {want}");
    // No targets: no heuristic.
    assert!(heuristic_formula(&[], &[], &c).is_none());
}

#[test]
fn exact_is_at_least_as_good_as_the_votes_on_the_exact_objective() {
    let m = model("h1_2");
    let p = Procedure::load_named("inguinal_hernia").unwrap();
    let t = targets(&p, 40, 11);
    let problem = Problem::new(&p, vec![&m, &m], &t).unwrap();
    let exact = plan(&problem, &small_opts(Method::Exact)).unwrap();
    assert!(exact.feasible(), "{:?}", exact.status);
    assert_eq!(exact.robots_clear, Some(true));
    let ex = exact_objective(&problem, &small_opts(Method::Exact), &exact).unwrap();
    for (h, s) in exact.humanoids.iter().zip(&ex) {
        assert!(
            (h.score.unwrap() - s).abs() < 1e-9,
            "reported score is the objective"
        );
    }
    for method in [Method::Base, Method::BaseMount] {
        let v = plan(&problem, &small_opts(method)).unwrap();
        assert!(v.feasible(), "{method}: {:?}", v.status);
        let vs = exact_objective(&problem, &small_opts(Method::Exact), &v).unwrap();
        let (a, b): (f64, f64) = (ex.iter().sum(), vs.iter().sum());
        // Exact searches clear placements only: a vote plan is comparable when clear, and is.
        assert_eq!(v.robots_clear, Some(true), "{method}");
        assert!(a >= b - 1e-9, "{method}: exact {a} < votes {b}");
    }
}

#[test]
fn plans_are_deterministic_and_consistent() {
    let m = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 30, 5);
    let problem = Problem::new(&p, vec![&m, &m], &t).unwrap();
    for method in Method::ALL {
        let a = plan(&problem, &small_opts(method)).unwrap();
        let b = plan(&problem, &small_opts(method)).unwrap();
        assert_eq!(a.humanoids, b.humanoids, "{method}");
        assert_eq!(
            a.table_height.to_bits(),
            b.table_height.to_bits(),
            "{method}"
        );
        if a.feasible() {
            let [lo, hi] = p.table.height_range;
            assert!(a.table_height >= lo - 1e-9 && a.table_height <= hi + 1e-9);
            for h in &a.humanoids {
                // Standing robots: the pelvis is at the standing height.
                assert!((h.base.z - m.robot.config.standing_base_height).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn bad_input_is_refused() {
    let m = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 5, 1);
    let err = Problem::new(&p, vec![&m], &t).err().unwrap().to_string();
    assert!(err.contains("4 ports") && err.contains("2 arms"), "{err}");
    let err = Problem::new(&p, vec![&m, &m, &m], &t)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("2 humanoid"), "{err}");
    assert!("teleport".parse::<Method>().is_err());
    assert!(PlanOptions::from_yaml("method: exact\ngrid: { step: -1 }\n").is_ok());
    let o = PlanOptions::from_yaml("method: base\ngrid: { step: -1 }\n").unwrap();
    let problem = Problem::new(&p, vec![&m, &m], &t).unwrap();
    let err = plan(&problem, &o).err().unwrap().to_string();
    assert!(err.contains("grid.step"), "{err}");
    assert!(PlanOptions::from_yaml("nonsense: 1\n").is_err());
}

#[test]
fn an_empty_admissible_region_is_an_error() {
    let path = trocar::task::procedure::resolve_procedure("cholecystectomy").unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // A room that holds the table but leaves no floor for a footprint beside it.
    let tight = text
        .replace("x: [-3.0, 3.0]", "x: [-1.0, 1.0]")
        .replace("y: [-2.5, 2.5]", "y: [-0.4, 0.4]");
    assert_ne!(tight, text, "the room lines of the fixture changed");
    let p = Procedure::from_yaml(&tight, &path).unwrap();
    let m = model("g1");
    let t = targets(&p, 5, 1);
    let problem = Problem::new(&p, vec![&m, &m], &t).unwrap();
    let err = plan(&problem, &small_opts(Method::BaseMount))
        .expect_err("an error")
        .to_string();
    assert!(err.contains("empty admissible base region"), "{err}");
}

/// `exact.balance` adds the worst arm's value to a humanoid's score: at a fixed placement the
/// difference between balance 1 and 0 is the smaller arm's covered fraction (plus at most its
/// dexterity term), and the balanced plan's worst arm is not worse than the plain one's.
#[test]
fn the_balance_term_adds_the_worst_arm() {
    let m = model("h1_2");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 40, 5);
    let problem = Problem::new(&p, vec![&m, &m], &t).unwrap();
    let plain = small_opts(Method::Exact);
    let mut balanced = plain.clone();
    balanced.exact.balance = 1.0;
    let a = plan(&problem, &plain).unwrap();
    assert!(a.feasible(), "{:?}", a.status);
    let s0 = exact_objective(&problem, &plain, &a).unwrap();
    let s1 = exact_objective(&problem, &balanced, &a).unwrap();
    let worst = |h: &trocar::placement::method::HumanoidPlacement| {
        h.map_coverage
            .iter()
            .flatten()
            .fold(f64::INFINITY, |m, &c| m.min(c))
    };
    for (h, (x0, x1)) in a.humanoids.iter().zip(s0.iter().zip(&s1)) {
        let d = x1 - x0;
        let w = worst(h);
        assert!(
            d >= w - 1e-9 && d <= w + 0.02 + 1e-9,
            "difference {d}, worst arm {w}"
        );
    }
    let b = plan(&problem, &balanced).unwrap();
    assert!(b.feasible(), "{:?}", b.status);
    let min_of = |pl: &trocar::placement::method::Placement| {
        pl.humanoids.iter().map(worst).fold(f64::INFINITY, f64::min)
    };
    assert!(
        min_of(&b) >= min_of(&a) - 1e-9,
        "{} < {}",
        min_of(&b),
        min_of(&a)
    );
}

/// `evaluate_placement` walks the ports in port order, reports after each one, stops at the first
/// error of the callback, and gives what per-port evaluation gives.
#[test]
fn evaluate_placement_walks_every_port_in_order() {
    use trocar::placement::evaluate::{evaluate_placement, EvalOptions, Evaluator, IkEvaluator};
    let m = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 30, 5);
    let problem = Problem::new(&p, vec![&m, &m], &t).unwrap();
    let placement = plan(&problem, &small_opts(Method::BaseMount)).unwrap();
    assert!(placement.feasible(), "{:?}", placement.status);
    let ev = IkEvaluator::new(
        EvalOptions {
            samples: 12,
            ..EvalOptions::default()
        },
        3,
    );
    let models = [m.as_ref(), m.as_ref()];
    let mut seen = Vec::new();
    let all = evaluate_placement(&ev, &placement, &models, &t, |done| {
        seen.push(done.len());
        Ok::<_, ()>(())
    })
    .unwrap();
    assert_eq!(all.len(), t.ports.len());
    assert_eq!(seen, (1..=t.ports.len()).collect::<Vec<_>>());
    assert!(all.windows(2).all(|w| w[0].port < w[1].port));
    for r in &all {
        let port = t.ports.iter().find(|q| q.port == r.port).unwrap();
        let h = &placement.humanoids[port.humanoid];
        let one = ev.evaluate_port(
            m.arm(port.arm),
            &h.base.world_from_base(),
            &h.mounts[port.arm.index()],
            port,
            &t,
            placement.table_height,
        );
        assert_eq!(
            (one.reached, one.samples),
            (r.reached, r.samples),
            "port {}",
            r.port
        );
    }
    let stopped = evaluate_placement(&ev, &placement, &models, &t, |done| {
        if done.len() == 2 {
            Err(done.len())
        } else {
            Ok(())
        }
    });
    assert_eq!(stopped, Err(2));
}

/// Regression: the heuristic's search for the nearest admissible base passed the ring radius as
/// the base's relative height, so no base was ever admissible under the 3D stance rule.
#[test]
fn the_heuristic_moves_its_base_to_the_nearest_admissible_stance() {
    use trocar::task::base_region::BaseRegion;
    let g1 = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 40, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    let h = plan(&problem, &small_opts(Method::Heuristic)).unwrap();
    assert!(h.feasible(), "{:?}", h.status);
    let region = BaseRegion::for_robot(&p, t.h0, &g1.robot.config)
        .unwrap()
        .with_body(&g1.robot, &p);
    for x in &h.humanoids {
        assert!(region.admits_at(&x.base, h.table_height), "{x:?}");
    }
    // The formula's bases stand under the table: both were moved, and say so.
    assert!(h.humanoids.iter().all(|x| x.note.is_some()));
}

/// The exact objective's counts (whose orientation bins are kept per base yaw) equal a count made
/// target by target through the arm's map lookup, whatever yaws were asked before and in what
/// order: more yaws than the cache keeps, each asked twice, at several positions and heights.
#[test]
fn exact_counts_match_the_map_lookup_at_every_yaw() {
    use trocar::kinematics::Frame;
    use trocar::placement::exact::ArmObjective;
    use trocar::placement::mount::{MountOptions, MountSet};
    use trocar::robot::Side;
    let m = model("h1_2");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 12, 3);
    let port = t.arm_port(0, Side::Left).unwrap();
    let arm = m.arm(Side::Left);
    let mounts = MountSet::new(
        &MountOptions {
            range_deg: 60.0,
            step_deg: 30.0,
            rolls_deg: vec![0.0],
        },
        m.robot.config.tool_mount.translation,
    )
    .unwrap();
    let obj = ArmObjective::new(arm, port, &mounts, t.h0);
    let all = (1u64 << mounts.len()) - 1;
    let by_lookup = |x: f64, y: f64, yaw: f64, r: f64| -> Vec<u32> {
        let world_from_base = Isometry3::from_parts(
            Translation3::new(x, y, r + t.h0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        let base_from_world = world_from_base.inverse();
        mounts
            .mounts
            .iter()
            .map(|mount| {
                let t0_from_ee = mount.t0_from_ee();
                port.targets
                    .iter()
                    .filter(|target| {
                        target.world_from_t0.iter().any(|w| {
                            let pose = base_from_world * w * t0_from_ee;
                            let f = Frame {
                                r: *pose.rotation.to_rotation_matrix().matrix(),
                                p: pose.translation.vector,
                            };
                            arm.lookup(&f).count > 0
                        })
                    })
                    .count() as u32
            })
            .collect()
    };
    let mut nonzero = 0;
    for round in 0..2 {
        for k in 0..300 {
            let yaw = -std::f64::consts::PI + k as f64 * 0.021;
            let (x, y, r) = (
                port.rcm.x - 0.45 * yaw.cos() + 0.01 * round as f64,
                port.rcm.y - 0.45 * yaw.sin(),
                0.3 + 0.05 * (k % 3) as f64,
            );
            let got = obj.counts(x, y, yaw, r, all);
            assert_eq!(got, by_lookup(x, y, yaw, r), "yaw {yaw}, round {round}");
            nonzero += got.iter().any(|&c| c > 0) as usize;
        }
    }
    assert!(nonzero > 100, "only {nonzero} bases reach any target");
}
