//! What the placement node relies on: the cancel token of `PlanOptions` / `EvalOptions` (a set
//! token stops the search and the IK evaluation at their first check), `exact::port_solution` (a
//! representative IK solution whose tool base is one of the port target's RCM-compliant
//! candidates), and open slots with a single possible assignment planned on that assignment.

mod placement_common;

use nalgebra::Translation3;
use placement_common::{model, small_opts, targets};
use trocar::cancel::Cancel;
use trocar::kinematics::{fk, ArmScratch};
use trocar::placement::evaluate::{evaluate_placement, EvalOptions, IkEvaluator};
use trocar::placement::exact::port_solution;
use trocar::placement::method::{plan, Method, PlanOptions, Problem};
use trocar::placement::PlacementError;
use trocar::robot::Side;
use trocar::task::procedure::Procedure;

/// [`small_opts`] with a smaller every-port search.
fn quick(method: Method) -> PlanOptions {
    let mut o = small_opts(method);
    o.grid.height_step = 0.2;
    o.exact.table_heights = 1;
    o.every_port.ik_targets = 12;
    o.every_port.table_heights = 1;
    o.every_port.candidates = 2;
    o.every_port.polish_rounds = 0;
    o
}

#[test]
fn the_token_is_shared_by_clones_and_ignored_by_equality_and_yaml() {
    let c = Cancel::new();
    let o = PlanOptions {
        cancel: c.clone(),
        ..PlanOptions::default()
    };
    assert_eq!(o, PlanOptions::default());
    assert!(!o.cancel.is_set());
    c.set();
    assert!(o.cancel.is_set());
    let yaml = serde_yaml::to_string(&o).unwrap();
    assert!(!yaml.contains("cancel"), "{yaml}");
    assert!(PlanOptions::from_yaml("cancel: true").is_err());
}

#[test]
fn a_set_token_stops_the_planner_and_the_evaluation_before_any_work() {
    let g1 = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 40, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    let placement = plan(&problem, &quick(Method::EveryPort)).unwrap();
    assert!(placement.feasible(), "{:?}", placement.status);

    let cancel = Cancel::new();
    cancel.set();
    for method in [Method::EveryPort, Method::Exact] {
        let o = PlanOptions {
            cancel: cancel.clone(),
            ..quick(method)
        };
        match plan(&problem, &o) {
            Err(PlacementError::Canceled) => {}
            Ok(out) => assert!(
                !out.feasible(),
                "{method}: no height searched after a cancel"
            ),
            Err(e) => panic!("{method}: {e}"),
        }
    }
    let eval = |cancel: Cancel| {
        let eo = EvalOptions {
            samples: 40,
            cancel,
            ..EvalOptions::default()
        };
        let ev = IkEvaluator::new(eo, 1).with_tools(p.tools.clone());
        evaluate_placement(&ev, &placement, &[&*g1, &*g1], &t, |_| Ok::<(), ()>(())).unwrap()
    };
    let canceled = eval(cancel.clone());
    assert_eq!(canceled.len(), p.ports.len());
    assert!(canceled
        .iter()
        .all(|r| r.reached == 0 && r.ik_attempts == 0));
    assert!(eval(Cancel::new()).iter().any(|r| r.reached > 0));
}

#[test]
fn port_solution_puts_the_tool_base_on_a_candidate_of_a_port_target() {
    let g1 = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 40, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    let placement = plan(&problem, &quick(Method::EveryPort)).unwrap();
    let shift = placement.table_height - t.h0;
    let mut solved = 0;
    for h in &placement.humanoids {
        let wb = h.base.world_from_base();
        for &(id, side) in &h.ports {
            let port = t.port(id).unwrap();
            let mount = &h.mounts[side.index()];
            let Some(q) = port_solution(g1.arm(side), port, &wb, &mount.t0_from_ee(), shift) else {
                continue;
            };
            solved += 1;
            let chain = g1.robot.arm(side);
            let world_from_t0 =
                wb * fk(chain, &mut ArmScratch::new(chain), &q) * mount.ee_from_t0();
            let up = Translation3::new(0.0, 0.0, shift);
            let nearest = port
                .tool_bases()
                .map(|c| (up * c).translation.vector - world_from_t0.translation.vector)
                .map(|d| d.norm())
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 2e-3,
                "port {id}: tool base {nearest} m from every candidate"
            );
            // The same inputs give the same solution.
            let again = port_solution(g1.arm(side), port, &wb, &mount.t0_from_ee(), shift);
            assert_eq!(again.as_ref(), Some(&q));
        }
    }
    assert!(solved > 0, "no port solved: the check is vacuous");
}

#[test]
fn an_open_port_with_one_free_arm_is_planned_on_that_arm() {
    let g1 = model("g1");
    let mut p = Procedure::load_named("cholecystectomy").unwrap();
    // Port 1 onto humanoid 0's left arm; port 2 (the procedure's on that arm) open: the only free arm
    // left is humanoid 0's right one.
    let held = |p: &Procedure, id: usize| p.ports.iter().position(|q| q.id == id).unwrap();
    let (i1, i2) = (held(&p, 1), held(&p, 2));
    assert_eq!((p.ports[i2].humanoid, p.ports[i2].arm), (0, Side::Left));
    (p.ports[i1].humanoid, p.ports[i1].arm) = (0, Side::Left);
    (p.ports[i2].humanoid_open, p.ports[i2].arm_open) = (true, true);
    assert_eq!(p.assignments(2, true).unwrap().len(), 1);
    let t = targets(&p, 40, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    let out = plan(&problem, &quick(Method::EveryPort)).unwrap();
    assert!(out.feasible(), "{:?}", out.status);
    let mut h0 = out.humanoids[0].ports.clone();
    h0.sort();
    assert_eq!(h0, vec![(1, Side::Left), (2, Side::Right)]);
}
