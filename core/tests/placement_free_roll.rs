//! The free shaft roll as a continuous variable: the analytic rate of ᵂT_t0(φ) against finite
//! differences, the feasible intervals against the wrist limits, targets the 12 fixed rolls miss and
//! the continuous roll reaches (each re-checked by FK from scratch), and the evaluation with the
//! continuous roll on and off.

mod placement_common;

use nalgebra::{Isometry3, Vector3};
use placement_common::model;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use trocar::geometry::pose_error;
use trocar::kinematics::ik::family::PoseFamily;
use trocar::kinematics::{fk, fk_all, ArmScratch, CollisionScratch, IkOptions};
use trocar::placement::evaluate::roll::{
    solve_free_roll, ArmRollFamily, FreeRoll, RollSolution, RollStarts,
};
use trocar::placement::evaluate::{IkSolver, LmIk, SolverScratch};
use trocar::placement::mount::Mount;
use trocar::placement::ArmModel;
use trocar::robot::Side;
use trocar::task::rcm::{g_rcm, insertion, rcm_candidates, RcmOptions, RollFamily};
use trocar::task::tool::Tool;

/// Tolerances of the solves whose results are re-checked at the tip: E within 10 µm / 1e-4 rad
/// keeps the tip (half a metre down the tool) well within 1 mm / 1° and the shaft within ε_rcm.
fn tight() -> IkOptions {
    IkOptions {
        max_solutions: 1,
        max_attempts: 1,
        max_iterations: 100,
        position_tolerance: 1e-5,
        angle_tolerance: 1e-4,
        ..IkOptions::default()
    }
}

/// A tip target the arm reaches at a roll φ* drawn with the tool's wrist near its pitch limit
/// (world = base): (tip, RCM, q*).
fn near_limit_target(
    rng: &mut Xoshiro256PlusPlus,
    arm: &ArmModel,
    tool: &Tool,
    t0_from_ee: &Isometry3<f64>,
) -> Option<(Isometry3<f64>, Vector3<f64>, Vec<f64>)> {
    let c = &arm.chain;
    let q: Vec<f64> = (0..c.dof())
        .map(|i| rng.random_range(c.lower[i]..=c.upper[i]))
        .collect();
    let mut s = ArmScratch::new(c);
    fk_all(c, &mut s, &q);
    if arm.collision.check(&s, &mut CollisionScratch::default()) {
        return None;
    }
    let world_from_t0 = fk(c, &mut s, &q) * t0_from_ee.inverse();
    let w = tool.wrist().unwrap();
    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let pitch = side * (w.upper[0] - rng.random_range(0.0..4f64.to_radians()));
    let yaw = rng.random_range(w.lower[1]..=w.upper[1]);
    let roll = rng.random_range(w.lower[2]..=w.upper[2]);
    let tip = world_from_t0 * tool.t0_from_tip(&[pitch, yaw, roll]).unwrap();
    let [s0, s1] = tool.insertion_range;
    let rcm = world_from_t0 * nalgebra::Point3::new(rng.random_range(s0..s1), 0.0, 0.0);
    Some((tip, rcm.coords, q))
}

/// The continuous solve with `q*` as the arm seed of every φ seed, then `extra` random starts (world = base).
fn solve_from(
    arm: &ArmModel,
    free: &FreeRoll,
    q_star: &[f64],
    extra: usize,
    seed: u64,
    t0_from_ee: &Isometry3<f64>,
    scratch: &mut SolverScratch,
) -> Option<RollSolution> {
    let arm_seeds = vec![vec![q_star.to_vec()]; free.seeds.len()];
    let starts = RollStarts {
        arm_seeds: &arm_seeds,
        attempts: arm_seeds.len() + extra,
        seed,
    };
    let base_from_world = Isometry3::identity();
    solve_free_roll(
        arm,
        free,
        &base_from_world,
        t0_from_ee,
        &starts,
        &tight(),
        scratch,
    )
    .0
}

/// Everything a reached target must satisfy, recomputed from the arm's joints (world = base).
fn check_by_fk(
    arm: &ArmModel,
    tool: &Tool,
    t0_from_ee: &Isometry3<f64>,
    tip: &Isometry3<f64>,
    rcm: &Vector3<f64>,
    sol: &RollSolution,
) {
    let c = &arm.chain;
    let mut s = ArmScratch::new(c);
    assert!(c.within_limits(&sol.q, 0.0));
    let world_from_t0 = fk(c, &mut s, &sol.q) * t0_from_ee.inverse();
    let joints = &sol.candidate.joints;
    let w = tool.wrist().unwrap();
    assert!(
        w.within_limits(&[joints[0], joints[1], joints[2]], 0.0),
        "{joints:?}"
    );
    let reached_tip = world_from_t0 * tool.t0_from_tip(joints).unwrap();
    let (dp, da) = pose_error(&reached_tip, tip);
    assert!(
        dp < 1e-3 && da < 1f64.to_radians(),
        "tip off by {dp} m, {da} rad"
    );
    assert!(g_rcm(&world_from_t0, rcm).norm() <= tool.eps_rcm);
    let s_in = insertion(&world_from_t0, rcm);
    assert!((tool.insertion_range[0]..=tool.insertion_range[1]).contains(&s_in));
    fk_all(c, &mut s, &sol.q);
    assert!(!arm.collision.check(&s, &mut CollisionScratch::default()));
}

/// ᵂT_t0(φ)'s analytic rate against central differences, for both tools and both branches, and
/// the arm family's (through a mount and a base) likewise.
#[test]
fn roll_rate_matches_finite_differences() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let m = model("g1");
    let arm = m.arm(Side::Left);
    let t0_from_ee = Mount::identity(m.robot.config.tool_mount.translation).t0_from_ee();
    let base_from_world = Isometry3::new(Vector3::new(0.3, -0.2, 0.9), Vector3::new(0.0, 0.0, 0.7));
    let mut checked = 0;
    for name in ["wristed", "endoscope"] {
        let tool = Tool::load_named(name).unwrap();
        for _ in 0..40 {
            let Some((tip, rcm, _)) = (if name == "wristed" {
                near_limit_target(&mut rng, arm, &tool, &t0_from_ee)
            } else {
                let tip = Isometry3::new(
                    Vector3::new(0.4, 0.1, 0.8),
                    Vector3::new(rng.random(), rng.random(), rng.random()),
                );
                let rcm = tip * nalgebra::Point3::new(-0.2, 0.0, 0.0);
                Some((tip, rcm.coords, Vec::new()))
            }) else {
                continue;
            };
            let family = RollFamily::new(&tool, &tip, &rcm).unwrap();
            for branch in 0..family.branches() {
                let phi = rng.random_range(0.0..std::f64::consts::TAU);
                let h = 1e-6;
                let (t, rate) = family.rate_at(phi, branch).unwrap();
                let (a, b) = (
                    family.rate_at(phi + h, branch).unwrap().0,
                    family.rate_at(phi - h, branch).unwrap().0,
                );
                let v = (a.translation.vector - b.translation.vector) / (2.0 * h);
                let w = (a.rotation * b.rotation.inverse()).scaled_axis() / (2.0 * h);
                let scale = 1.0 + rate.linear.norm() + rate.angular.norm();
                assert!(
                    (v - rate.linear).norm() < 1e-5 * scale,
                    "{name} v {v} vs {}",
                    rate.linear
                );
                assert!(
                    (w - rate.angular).norm() < 1e-5 * scale,
                    "{name} ω {w} vs {}",
                    rate.angular
                );
                // The family the LM sees: E in B.
                let f = ArmRollFamily {
                    family: &family,
                    branch,
                    base_from_world,
                    t0_from_ee,
                };
                let (e, ve, we) = f.pose_and_rate(phi).unwrap();
                assert!(
                    (e.translation.vector - (base_from_world * t * t0_from_ee).translation.vector)
                        .norm()
                        < 1e-12
                );
                let (ea, eb) = (
                    f.pose_and_rate(phi + h).unwrap().0,
                    f.pose_and_rate(phi - h).unwrap().0,
                );
                let v = (ea.translation.vector - eb.translation.vector) / (2.0 * h);
                let w = (ea.rotation * eb.rotation.inverse()).scaled_axis() / (2.0 * h);
                assert!((v - ve).norm() < 1e-5 * scale && (w - we).norm() < 1e-5 * scale);
                checked += 1;
            }
        }
    }
    assert!(checked > 40, "{checked}");
}

/// Wristed targets with the wrist near a limit: some are missed by IK on all 12 × 2 fixed-roll
/// candidates and reached by the continuous roll, from the same arm seed and as many random starts.
/// Every continuous solution passes the FK re-check; every discrete success is also a continuous one.
#[test]
fn continuous_roll_reaches_targets_the_fixed_rolls_miss() {
    let m = model("g1");
    let arm = m.arm(Side::Left);
    let tool = Tool::load_named("wristed").unwrap();
    let t0_from_ee = Mount::identity(m.robot.config.tool_mount.translation).t0_from_ee();
    let lm = LmIk {
        opts: tight(),
        self_motion_steps: 0,
    };
    let mut scratch = SolverScratch::new(arm);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(20);
    let (mut tried, mut discrete, mut continuous, mut only_continuous) = (0, 0, 0, 0);
    while tried < 60 {
        let Some((tip, rcm, q_star)) = near_limit_target(&mut rng, arm, &tool, &t0_from_ee) else {
            continue;
        };
        tried += 1;
        let seed = rng.random::<u64>();
        let cands = rcm_candidates(&tool, &tip, &rcm, &RcmOptions::default());
        let hit_discrete = cands.iter().enumerate().any(|(k, c)| {
            let pose = c.world_from_t0 * t0_from_ee;
            lm.solve(
                arm,
                &pose,
                std::slice::from_ref(&q_star),
                5,
                seed ^ k as u64,
                &mut scratch,
            )
            .is_some()
        });
        let free = FreeRoll::new(RollFamily::new(&tool, &tip, &rcm).unwrap(), 12);
        let extra = 4 * cands.len().max(1);
        let sol = solve_from(arm, &free, &q_star, extra, seed, &t0_from_ee, &mut scratch);
        if let Some(sol) = &sol {
            check_by_fk(arm, &tool, &t0_from_ee, &tip, &rcm, sol);
            assert!(free
                .seeds
                .iter()
                .any(|s| s.branch == sol.branch && s.interval.contains(sol.phi)));
        }
        discrete += usize::from(hit_discrete);
        continuous += usize::from(sol.is_some());
        only_continuous += usize::from(sol.is_some() && !hit_discrete);
    }
    eprintln!("{tried} targets: discrete {discrete}, continuous {continuous}, continuous only {only_continuous}");
    assert!(only_continuous >= 3, "continuous only {only_continuous}");
    assert!(continuous >= discrete);
}

/// Accepted rolls stay where the wrist and the insertion allow: every interval's ends are feasible and
/// a step beyond them is not; every continuous solution's roll lies in a feasible interval of its
/// branch with the wrist joints within their limits — also from seeds that start outside.
#[test]
fn continuous_solve_never_accepts_a_roll_outside_the_wrist_limits() {
    let m = model("g1");
    let arm = m.arm(Side::Left);
    let tool = Tool::load_named("wristed").unwrap();
    let w = *tool.wrist().unwrap();
    let t0_from_ee = Mount::identity(m.robot.config.tool_mount.translation).t0_from_ee();
    let mut scratch = SolverScratch::new(arm);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
    let (mut bounded, mut solved) = (0, 0);
    for _ in 0..80 {
        let Some((tip, rcm, q_star)) = near_limit_target(&mut rng, arm, &tool, &t0_from_ee) else {
            continue;
        };
        let family = RollFamily::new(&tool, &tip, &rcm).unwrap();
        let mut free = FreeRoll::new(family.clone(), 12);
        for (branch, list) in free.intervals.iter().enumerate() {
            for i in list.iter().filter(|i| !i.is_full()) {
                bounded += 1;
                assert!(family.feasible(i.lo, branch) && family.feasible(i.hi, branch));
                assert!(
                    !family.feasible(i.lo - 1e-6, branch) && !family.feasible(i.hi + 1e-6, branch)
                );
                let c = family.candidate_at(0.5 * (i.lo + i.hi), branch).unwrap();
                assert!(w.within_limits(&[c.joints[0], c.joints[1], c.joints[2]], 0.0));
            }
        }
        // Seeds placed just outside their intervals: the solve clamps them in.
        for s in free.seeds.iter_mut().filter(|s| !s.interval.is_full()) {
            s.phi = s.interval.hi + 0.2;
        }
        let sol = solve_from(
            arm,
            &free,
            &q_star,
            8,
            rng.random(),
            &t0_from_ee,
            &mut scratch,
        );
        if let Some(sol) = sol {
            solved += 1;
            assert!(
                free.intervals[sol.branch]
                    .iter()
                    .any(|i| i.contains(sol.phi)),
                "φ {}",
                sol.phi
            );
            check_by_fk(arm, &tool, &t0_from_ee, &tip, &rcm, &sol);
        }
    }
    assert!(
        bounded > 20 && solved > 10,
        "{bounded} bounded intervals, {solved} solved"
    );
}

/// The evaluation on a planned cholecystectomy (small G1 map): with the continuous roll every port
/// reaches and predicts at least what the discrete candidates do, deterministically; without the
/// tools it is the discrete evaluation.
#[test]
fn evaluation_with_the_continuous_roll_contains_the_discrete_one() {
    use trocar::placement::evaluate::{EvalOptions, Evaluator, IkEvaluator};
    use trocar::placement::method::{plan, Method, PlanOptions, Problem};
    use trocar::task::procedure::Procedure;
    let m = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let n = std::env::var("TROCAR_FREE_ROLL_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120);
    // The placement is planned on its own small sample, so it does not change with n.
    let planned_on = placement_common::targets(&p, 40, 5);
    let problem = Problem::new(&p, vec![&m, &m], &planned_on).unwrap();
    let mut o = PlanOptions {
        method: Method::BaseMount,
        vote_targets: 20,
        ..PlanOptions::default()
    };
    (o.grid.step, o.grid.yaw_step_deg, o.mounts.step_deg) = (0.1, 30.0, 30.0);
    let placement = plan(&problem, &o).unwrap();
    assert!(placement.feasible(), "{:?}", placement.status);
    let t = placement_common::targets(&p, n, 6);
    let roll_attempts = std::env::var("TROCAR_FREE_ROLL_ATTEMPTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(EvalOptions::default().roll_attempts);
    let opts = |continuous_roll| EvalOptions {
        samples: n,
        continuous_roll,
        roll_attempts,
        ..EvalOptions::default()
    };
    let on = IkEvaluator::new(opts(true), 3).with_tools(p.tools.clone());
    let off = IkEvaluator::new(opts(false), 3).with_tools(p.tools.clone());
    let no_tools = IkEvaluator::new(opts(true), 3);
    let (mut more, mut total) = (0, 0);
    for port in &t.ports {
        let h = &placement.humanoids[port.humanoid];
        let eval = |ev: &IkEvaluator<_>| {
            ev.evaluate_port(
                m.arm(port.arm),
                &h.base.world_from_base(),
                &h.mounts[port.arm.index()],
                port,
                &t,
                placement.table_height,
            )
        };
        let (a, b, c) = (eval(&off), eval(&on), eval(&no_tools));
        eprintln!(
            "port {} ({}): discrete reach {}/{} predicted {:.3} {:.3} s; continuous reach {}/{} predicted {:.3} {:.3} s",
            port.port, port.tool, a.reached, a.samples, a.predicted, a.seconds, b.reached, b.samples, b.predicted, b.seconds
        );
        assert!(
            b.reached >= a.reached && b.predicted >= a.predicted,
            "port {}",
            port.port
        );
        assert_eq!((c.reached, c.predicted), (a.reached, a.predicted));
        assert_eq!(eval(&on).reached, b.reached, "deterministic");
        (more, total) = (more + b.reached - a.reached, total + b.samples);
    }
    // The last pass does reach targets the discrete candidates miss.
    assert!(more > 0, "no target gained over {total}");
}

/// A G1 stance and mount that reach cholecystectomy port 1, near the one every-port picks for
/// ports 1 and 2 (the patient's left side).
fn port_one_stance(
    m: &trocar::placement::RobotModel,
) -> (
    trocar::task::base_region::BasePose,
    trocar::placement::mount::Mount,
) {
    let base = trocar::task::base_region::BasePose {
        x: -0.1,
        y: -0.44,
        z: m.robot.config.standing_base_height,
        yaw: 88f64.to_radians(),
    };
    let mount = trocar::placement::mount::Mount {
        roll: 0.0,
        pitch: 45f64.to_radians(),
        yaw: 0.0,
        translation: [0.0; 3],
    };
    (base, mount)
}

/// A shaft that touches the robot's body from anywhere (1 m thick) leaves no candidate in any pass,
/// the continuous roll's included; a real shaft leaves the reach.
#[test]
fn a_shaft_through_the_body_is_not_a_reach() {
    use trocar::placement::evaluate::{EvalOptions, Evaluator, IkEvaluator};
    use trocar::task::procedure::Procedure;
    let m = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = placement_common::targets(&p, 40, 8);
    let port = t.port(1).unwrap();
    let (base, mount) = port_one_stance(&m);
    let eval = |radius: f64| {
        let ev = IkEvaluator::new(
            EvalOptions {
                samples: 40,
                shaft_radius: radius,
                ..EvalOptions::default()
            },
            2,
        )
        .with_tools(p.tools.clone());
        ev.evaluate_port(
            m.arm(port.arm),
            &base.world_from_base(),
            &mount,
            port,
            &t,
            0.72,
        )
    };
    let (real, thick) = (eval(0.005), eval(1.0));
    assert!(real.reached >= 20, "{}/{}", real.reached, real.samples);
    assert_eq!((thick.reached, thick.predicted), (0, 0.0));
}

/// The clearance figure: the reach itself ignores the table and patient (the reference's
/// convention); the clear reach drops when a solid fills the space over the port, and stays within
/// the reach otherwise.
#[test]
fn arm_and_shaft_over_the_patient_are_counted_apart() {
    use trocar::placement::evaluate::{EvalOptions, Evaluator, IkEvaluator};
    use trocar::task::procedure::{procedures_dir, Procedure};
    use trocar::task::stance::StanceScene;
    let m = model("g1");
    let path = procedures_dir().join("cholecystectomy.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let p = Procedure::from_yaml(&text, &path).unwrap();
    // A solid on port 1's cone axis, 25 cm out from its RCM (in T), where the shafts leave and
    // the hand holds them.
    let blob = text.replace(
        "patient:\n",
        "patient:\n  - { name: blob, sphere: { centre: [0.07, -0.195, 0.39], radius: 0.2 } }\n",
    );
    let crowded = Procedure::from_yaml(&blob, &path).unwrap();
    let t = placement_common::targets(&p, 40, 8);
    let port = t.port(1).unwrap();
    let (base, mount) = port_one_stance(&m);
    let eval = |scene: StanceScene| {
        let ev = IkEvaluator::new(
            EvalOptions {
                samples: 40,
                ..EvalOptions::default()
            },
            2,
        )
        .with_tools(p.tools.clone())
        .with_scene(scene);
        ev.evaluate_port(
            m.arm(port.arm),
            &base.world_from_base(),
            &mount,
            port,
            &t,
            0.72,
        )
    };
    let (open, blocked) = (eval(StanceScene::new(&p)), eval(StanceScene::new(&crowded)));
    assert_eq!(open.reached, blocked.reached, "the reach ignores the scene");
    assert!(open.reached >= 20, "{}/{}", open.reached, open.samples);
    let (c_open, c_blocked) = (open.reached_clear.unwrap(), blocked.reached_clear.unwrap());
    assert!(
        c_open <= open.reached && c_open * 10 >= open.reached * 8,
        "{c_open} of {}",
        open.reached
    );
    assert_eq!(
        c_blocked, 0,
        "{c_blocked} of {} clear through the blob",
        blocked.reached
    );
}
