//! Warm re-planning of the every-port method on small maps: after seeded port moves of 1–5 cm, a
//! plan started from the previous plan serves the worst port as well as a plan from scratch (on
//! targets neither saw: within a point on average, and each case within the resolution of the
//! planner's IK ranking), and a warm start that does not fit the goal is planned cold.

mod placement_common;

use nalgebra::Vector3;
use placement_common::{model, targets};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::sync::Arc;
use trocar::placement::evaluate::{evaluate_placement, EvalOptions, IkEvaluator};
use trocar::placement::every_port::WarmStart;
use trocar::placement::method::{plan, Method, Placement, PlanOptions, Problem};
use trocar::placement::targets::TaskTargets;
use trocar::placement::RobotModel;
use trocar::task::procedure::Procedure;

fn opts() -> PlanOptions {
    placement_common::every_port_opts(Method::EveryPort)
}

/// The worst port's IK-verified reach on an independent evaluation set.
fn worst(placement: &Placement, models: &[&RobotModel], eval_set: &TaskTargets) -> f64 {
    let ev = IkEvaluator::new(
        EvalOptions {
            samples: 200,
            ..EvalOptions::default()
        },
        7,
    );
    evaluate_placement(&ev, placement, models, eval_set, |_| Ok::<(), ()>(()))
        .unwrap()
        .iter()
        .map(|p| p.rate)
        .fold(f64::INFINITY, f64::min)
}

/// `p` with ports moved: each port with probability one half, by 1–5 cm in a random direction of
/// the table's plane (RCM and cone apex together).
fn moved(p: &Procedure, rng: &mut Xoshiro256PlusPlus) -> (Procedure, f64) {
    let mut out = p.clone();
    let mut largest: f64 = 0.0;
    for (k, port) in out.ports.iter_mut().enumerate() {
        if k > 0 && rng.random::<bool>() {
            continue;
        }
        let (d, a) = (
            rng.random_range(0.01..0.05),
            rng.random_range(0.0..std::f64::consts::TAU),
        );
        let v = Vector3::new(d * a.cos(), d * a.sin(), 0.0);
        port.rcm += v;
        port.cone.apex += v;
        largest = largest.max(d);
    }
    (out, largest)
}

/// Seeded goals with moved ports.
const CASES: u64 = 6;

/// How far one case's warm worst port may fall below the cold one's.
const PER_CASE: f64 = 1.0 / 30.0 + 1e-9;

/// On average over the cases, the warm plan serves the worst port as well as a cold one, within a
/// point; each case within the planner's own resolution.
#[test]
fn a_warm_re_plan_serves_the_worst_port_as_well_as_a_cold_one() {
    let g1 = model("g1");
    let models = [&*g1, &*g1];
    let base = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&base, 60, 3);
    let first = plan(&Problem::new(&base, vec![&g1, &g1], &t).unwrap(), &opts()).unwrap();
    let warm = Arc::new(WarmStart::from_placement(&first).unwrap());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(20);
    let mut warm_plans = 0;
    let mut sums = (0.0, 0.0);
    for case in 0..CASES {
        let (p, d) = moved(&base, &mut rng);
        let t = targets(&p, 60, 3);
        let eval_set = targets(&p, 200, 1000 + case);
        let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
        let cold = plan(&problem, &opts()).unwrap();
        let w = plan(
            &problem,
            &PlanOptions {
                warm_start: Some(warm.clone()),
                ..opts()
            },
        )
        .unwrap();
        assert!(cold.feasible() && w.feasible(), "case {case}");
        assert!(!cold.warm_start);
        warm_plans += w.warm_start as usize;
        let (rc, rw) = (
            worst(&cold, &models, &eval_set),
            worst(&w, &models, &eval_set),
        );
        // Per case, within the resolution of the planner's IK ranking (its 30 targets per port):
        // two plans around the same stance differ by that much on an independent set.
        assert!(
            rw >= rc - PER_CASE,
            "case {case} (ports moved up to {:.1} cm): warm {rw:.3} vs cold {rc:.3}",
            d * 100.0
        );
        sums.0 += rw;
        sums.1 += rc;
    }
    let n = CASES as f64;
    assert!(
        sums.0 / n >= sums.1 / n - 0.01,
        "mean worst port: warm {:.3} vs cold {:.3}",
        sums.0 / n,
        sums.1 / n
    );
    assert!(
        warm_plans >= 3,
        "only {warm_plans} of {CASES} re-plans were warm"
    );
}

#[test]
fn a_warm_start_that_does_not_fit_is_planned_cold() {
    let g1 = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 60, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    let first = plan(&problem, &opts()).unwrap();
    let cold = |w: WarmStart| {
        let out = plan(
            &problem,
            &PlanOptions {
                warm_start: Some(Arc::new(w)),
                ..opts()
            },
        )
        .unwrap();
        assert!(out.feasible());
        out.warm_start
    };
    let good = WarmStart::from_placement(&first).unwrap();
    assert!(cold(good.clone()), "the plan's own warm start is used");
    // Another robot, another assignment, a table height the table cannot take.
    let mut other_robot = good.clone();
    other_robot.humanoids[1].robot = "h1".into();
    let mut swapped = good.clone();
    let (a, b) = (
        swapped.humanoids[0].ports.clone(),
        swapped.humanoids[1].ports.clone(),
    );
    swapped.humanoids[0].ports = b;
    swapped.humanoids[1].ports = a;
    let mut too_high = good;
    too_high.table_height = 5.0;
    for (what, w) in [
        ("robot", other_robot),
        ("assignment", swapped),
        ("height", too_high),
    ] {
        assert!(!cold(w), "{what}: planned warm");
    }
}
