//! The every-port method on small maps: it trades the summed objective for the worst port, finds a
//! better port assignment than the YAML's when the YAML leaves it open, and refuses open ports
//! that cannot be assigned.

mod placement_common;

use placement_common::{model, targets};
use trocar::placement::evaluate::{evaluate_placement, EvalOptions, IkEvaluator, PortReach};
use trocar::placement::method::{exact_objective, plan, Method, Placement, Problem};
use trocar::placement::targets::TaskTargets;
use trocar::placement::RobotModel;
use trocar::robot::Side;
use trocar::task::procedure::{procedures_dir, Procedure};

use placement_common::every_port_opts as opts;

/// IK-verified reach of every port on an evaluation set independent of the optimization sample.
fn reach(placement: &Placement, models: &[&RobotModel], eval_set: &TaskTargets) -> Vec<PortReach> {
    let ev = IkEvaluator::new(
        EvalOptions {
            samples: 200,
            ..EvalOptions::default()
        },
        7,
    );
    evaluate_placement(&ev, placement, models, eval_set, |_| Ok::<(), ()>(())).unwrap()
}

fn worst(r: &[PortReach]) -> f64 {
    r.iter().map(|p| p.rate).fold(f64::INFINITY, f64::min)
}

#[test]
fn the_worst_port_wins_over_the_summed_objective() {
    let g1 = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 60, 3);
    let eval_set = targets(&p, 200, 1234);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    let summed = plan(&problem, &opts(Method::Exact)).unwrap();
    let every = plan(&problem, &opts(Method::EveryPort)).unwrap();
    assert!(summed.feasible() && every.feasible());
    assert_eq!(every.method, Method::EveryPort);
    // The summed map objective prefers the exact method's bases ...
    let s_summed: f64 = exact_objective(&problem, &opts(Method::Exact), &summed)
        .unwrap()
        .iter()
        .sum();
    let s_every: f64 = exact_objective(&problem, &opts(Method::Exact), &every)
        .unwrap()
        .iter()
        .sum();
    assert!(s_summed >= s_every, "{s_summed} vs {s_every}");
    // ... but the every-port bases serve the worst port better, on targets neither method saw.
    let models = [&*g1, &*g1];
    let (rs, re) = (
        reach(&summed, &models, &eval_set),
        reach(&every, &models, &eval_set),
    );
    assert!(
        worst(&re) > worst(&rs) + 0.05,
        "worst port: every-port {:.3} vs exact {:.3}",
        worst(&re),
        worst(&rs)
    );
    assert_eq!(every.robots_clear, Some(true));
}

/// Cholecystectomy with humanoid 1's two ports (3 and 4) on `arm: any`.
fn open_arms() -> Procedure {
    let path = procedures_dir().join("cholecystectomy.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut out = String::new();
    let mut port = 0;
    for line in text.lines() {
        if let Some(id) = line.trim_start().strip_prefix("- id: ") {
            port = id.split_whitespace().next().unwrap().parse().unwrap();
        }
        if (port == 3 || port == 4) && line.trim_start().starts_with("arm:") {
            out.push_str("    arm: any\n");
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    Procedure::from_yaml(&out, &path).unwrap()
}

#[test]
fn an_open_assignment_is_chosen_by_the_planner() {
    let g1 = model("g1");
    let p = open_arms();
    // On load the open ports take the first free arms (port 3 left, port 4 right); the shipped
    // file has 3 on the right arm and 4 on the left.
    let on = |p: &Procedure, id: usize| {
        let port = p.ports.iter().find(|x| x.id == id).unwrap();
        (port.humanoid, port.arm)
    };
    assert_eq!((on(&p, 3), on(&p, 4)), ((1, Side::Left), (1, Side::Right)));
    assert_eq!(p.assignments(2, true).unwrap().len(), 2);
    let t = targets(&p, 60, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    // The fixture: with the reference's narrow mount set, the arm matters for ports 3 and 4 (the
    // wide set of every-port can turn the tool to either arm).
    let narrow = || {
        let mut o = opts(Method::EveryPort);
        o.every_port.mounts = o.mounts.clone();
        o
    };
    let chosen = plan(&problem, &narrow()).unwrap();
    assert!(chosen.feasible());
    let h1 = &chosen.humanoids[1];
    let mut ports = h1.ports.clone();
    ports.sort();
    assert_eq!(
        ports,
        vec![(3, Side::Left), (4, Side::Right)],
        "{:?}",
        h1.note
    );
    assert!(h1.note.as_deref().unwrap().contains("assignment"));
    // The shipped assignment, planned as given, is worse on an independent set.
    let shipped = Procedure::load_named("cholecystectomy").unwrap();
    assert_eq!(
        (on(&shipped, 3), on(&shipped, 4)),
        ((1, Side::Right), (1, Side::Left))
    );
    let fixed = plan(
        &Problem::new(&shipped, vec![&g1, &g1], &targets(&shipped, 60, 3)).unwrap(),
        &narrow(),
    )
    .unwrap();
    let eval_set = targets(&p, 200, 99);
    let models = [&*g1, &*g1];
    let (rc, rf) = (
        reach(&chosen, &models, &eval_set),
        reach(&fixed, &models, &eval_set),
    );
    assert!(
        worst(&rc) > worst(&rf) + 0.05,
        "{} vs {}",
        worst(&rc),
        worst(&rf)
    );
    // The evaluation follows the chosen arms.
    let r3 = rc.iter().find(|r| r.port == 3).unwrap();
    assert_eq!((r3.humanoid, r3.arm), (1, Side::Left));
}

#[test]
fn open_ports_that_cannot_be_assigned_are_refused_by_field() {
    let path = procedures_dir().join("cholecystectomy.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let all_any = text
        .lines()
        .map(|l| {
            let s = l.trim_start();
            if s.starts_with("humanoid:") {
                "    humanoid: any".to_string()
            } else if s.starts_with("arm:") {
                "    arm: any".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let p = Procedure::from_yaml(&all_any, &path).unwrap();
    // Four ports need two robots' arms: one robot has too few.
    let e = p.assignments(1, true).unwrap_err().to_string();
    assert!(e.contains("humanoid") && e.contains("any"), "{e}");
    let g1 = model("g1");
    let t = targets(&p, 10, 3);
    let e = Problem::new(&p, vec![&g1], &t).err().unwrap().to_string();
    assert!(e.contains("4 ports"), "{e}");
    // With two identical robots, relabelled humanoids are listed once: 4! / 2.
    assert_eq!(p.assignments(2, true).unwrap().len(), 12);
    assert_eq!(p.assignments(2, false).unwrap().len(), 24);
    // A word other than 'any' names the field.
    let bad = text.replacen("arm: right", "arm: either", 1);
    let e = Procedure::from_yaml(&bad, &path).unwrap_err().to_string();
    assert!(e.contains("any"), "{e}");
}

#[test]
fn a_short_port_is_explained_target_by_target() {
    use trocar::placement::shortfall::explain_port;
    let g1 = model("g1");
    let p = Procedure::load_named("cholecystectomy").unwrap();
    let t = targets(&p, 60, 3);
    let problem = Problem::new(&p, vec![&g1, &g1], &t).unwrap();
    // The exact method's side-on stance leaves a port short (see the first test).
    let placement = plan(&problem, &opts(Method::Exact)).unwrap();
    let eval_set = targets(&p, 200, 1234);
    let models = [&*g1, &*g1];
    let r = reach(&placement, &models, &eval_set);
    let short = r.iter().min_by(|a, b| a.rate.total_cmp(&b.rate)).unwrap();
    assert!(short.rate < 0.9, "{short:?}");
    assert_eq!(short.unreached.len(), short.samples - short.reached);
    let h = &placement.humanoids[short.humanoid];
    let s = explain_port(
        models[short.humanoid].arm(short.arm),
        &h.base.world_from_base(),
        &h.mounts[short.arm.index()],
        eval_set.port(short.port).unwrap(),
        placement.table_height - eval_set.h0,
        short,
        &EvalOptions::default(),
        50,
    );
    assert_eq!(s.unreached, short.unreached.len());
    assert_eq!(s.classified, s.unreached.min(50));
    let sum = s.out_of_reach + s.orientation + s.self_collision + s.wrist_limits;
    assert_eq!(sum, s.classified, "{s:?}");
    assert_eq!(s.out_of_reach > 0, s.out_of_reach_median_cm.is_some());
    assert!(
        s.summary.contains(&format!("port {}", short.port)),
        "{}",
        s.summary
    );
}
