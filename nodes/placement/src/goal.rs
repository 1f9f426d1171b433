//! A goal checked and turned into what the planner takes: the procedure with the goal's port
//! refinements applied (a `PortSpec`'s empty `humanoid`/`arm` opens that slot for the planner, a
//! given one fixes it), the humanoid names, the method and the targets per port. Every refusal
//! names the goal field at fault (`ports[1].arm: ...`).

use crate::config::Config;
use crate::stop::Stop;
use nalgebra::{Point3, Vector3};
use trocar::placement::method::Method;
use trocar::placement::targets::{
    ConeTargets, Target, TargetGenerator, TaskTargets, OPTIMIZATION_SALT,
};
use trocar::robot::Side;
use trocar::task::procedure::{list_procedures, Procedure};
use trocar::task::rcm::{rcm_candidates, RcmOptions};
use trocar_msgs::action::PlanPlacementGoal;
use trocar_msgs::msg::PortSpec;
use trocar_node::convert::{iso_from_pose, vector_from_point};

/// A checked goal.
pub struct Checked {
    pub procedure: Procedure,
    /// `<robot>_<i>` per humanoid.
    pub names: Vec<String>,
    pub method: Method,
    /// IK-verified targets per port.
    pub n: usize,
}

/// Only names: a goal must not make the node read arbitrary files.
pub fn plain_name(field: &str, s: &str) -> Result<(), Stop> {
    if s.is_empty() || s.contains('/') || s.contains('\\') || s.contains("..") {
        Err(Stop::bad(format!("{field}: '{s}' is not a name")))
    } else {
        Ok(())
    }
}

pub fn humanoid_name(robot: &str, h: usize) -> String {
    format!("{robot}_{h}")
}

/// Check the goal's scalar fields, load its procedure and apply its `ports` (no robot is loaded).
pub fn check(g: &PlanPlacementGoal, cfg: &Config) -> Result<Checked, Stop> {
    if g.procedure.is_empty() {
        return Err(Stop::bad(format!(
            "procedure: empty; name one of {} (it gives the table, patient, room and ports)",
            list_procedures().join(", ")
        )));
    }
    plain_name("procedure", &g.procedure)?;
    let mut procedure =
        Procedure::load_named(&g.procedure).map_err(|e| Stop::bad(format!("procedure: {e}")))?;
    let method: Method = if g.method.is_empty() {
        cfg.method
    } else {
        g.method
            .parse()
            .map_err(|e| Stop::bad(format!("method: {e}")))?
    };
    if g.robots.is_empty() {
        return Err(Stop::bad(format!(
            "robots: empty; procedure '{}' needs {} robot(s), one per humanoid",
            procedure.name,
            procedure.humanoid_count()
        )));
    }
    for (i, r) in g.robots.iter().enumerate() {
        plain_name(&format!("robots[{i}]"), r)?;
    }
    let n = if g.n_targets == 0 {
        cfg.eval_samples
    } else {
        g.n_targets as usize
    };
    if n > cfg.max_targets {
        return Err(Stop::bad(format!(
            "n_targets: {n} exceeds the limit of {} per port (parameter max_targets)",
            cfg.max_targets
        )));
    }
    let names: Vec<String> = g
        .robots
        .iter()
        .enumerate()
        .map(|(h, r)| humanoid_name(r, h))
        .collect();
    refine_ports(&mut procedure, &g.ports, &names, cfg.max_targets)?;
    check_open_slots(&procedure, &g.ports, method)?;
    trocar::placement::method::check_robots(&procedure, g.robots.len())
        .map_err(|e| Stop::bad(format!("robots: {e}")))?;
    Ok(Checked {
        procedure,
        names,
        method,
        n,
    })
}

/// Apply each `PortSpec`'s tool, humanoid and arm to the procedure's port, checking every field.
fn refine_ports(
    procedure: &mut Procedure,
    specs: &[PortSpec],
    names: &[String],
    max_targets: usize,
) -> Result<(), Stop> {
    let mut seen = Vec::new();
    for (i, s) in specs.iter().enumerate() {
        let f = |field: &str| format!("ports[{i}].{field}");
        let id = s.id as usize;
        if seen.contains(&id) {
            return Err(Stop::bad(format!("{}: port {id} is given twice", f("id"))));
        }
        seen.push(id);
        let table = procedure.table;
        let h0 = table.default_height;
        let pname = procedure.name.clone();
        let port = procedure
            .ports
            .iter_mut()
            .find(|p| p.id == id)
            .ok_or_else(|| {
                Stop::bad(format!("{}: no port {id} in procedure '{pname}'", f("id")))
            })?;
        if !s.tool.is_empty() && s.tool != port.tool {
            return Err(Stop::bad(format!(
                "{}: port {id} uses tool '{}' in procedure '{pname}', the goal says '{}'",
                f("tool"),
                port.tool,
                s.tool
            )));
        }
        if s.humanoid.is_empty() {
            port.humanoid_open = true;
        } else {
            let h = names.iter().position(|n| *n == s.humanoid).ok_or_else(|| {
                Stop::bad(format!(
                    "{}: '{}' is not a humanoid of this goal ({})",
                    f("humanoid"),
                    s.humanoid,
                    names.join(", ")
                ))
            })?;
            (port.humanoid, port.humanoid_open) = (h, false);
        }
        match s.arm.as_str() {
            "" => port.arm_open = true,
            "left" => (port.arm, port.arm_open) = (Side::Left, false),
            "right" => (port.arm, port.arm_open) = (Side::Right, false),
            a => {
                return Err(Stop::bad(format!(
                    "{}: '{a}' is not an arm (left, right, or empty for the planner's choice)",
                    f("arm")
                )))
            }
        }
        let rcm = vector_from_point(&s.rcm).map_err(|e| Stop::bad(format!("{}: {e}", f("rcm"))))?;
        check_tip_targets(s, &f, max_targets)?;
        if !s.tip_targets.poses.is_empty() {
            let world_from_table = table
                .world_from_table(h0)
                .map_err(|e| Stop::internal(format!("table: {e}")))?;
            let in_table = world_from_table.inverse() * Point3::from(rcm);
            if table.top_contains(&in_table.coords) || table.base.contains(&in_table.coords) {
                return Err(Stop::bad(format!(
                    "{}: ({:.3}, {:.3}, {:.3}) m lies inside the table (world frame at the default height {h0} m)",
                    f("rcm"),
                    rcm.x,
                    rcm.y,
                    rcm.z
                )));
            }
        }
    }
    check_one_port_per_arm(procedure, specs, names)
}

fn check_tip_targets(
    s: &PortSpec,
    f: &dyn Fn(&str) -> String,
    max_targets: usize,
) -> Result<(), Stop> {
    let poses = &s.tip_targets.poses;
    if poses.len() > max_targets {
        return Err(Stop::bad(format!(
            "{}: {} tip targets exceed the limit of {max_targets} (parameter max_targets)",
            f("tip_targets"),
            poses.len()
        )));
    }
    let frame = &s.tip_targets.header.frame_id;
    if !(frame.is_empty() || frame == "world") {
        return Err(Stop::bad(format!(
            "{}: unknown frame '{frame}' (must be 'world')",
            f("tip_targets.header.frame_id")
        )));
    }
    for (k, p) in poses.iter().enumerate() {
        iso_from_pose(p).map_err(|e| Stop::bad(format!("{}[{k}]: {e}", f("tip_targets"))))?;
    }
    Ok(())
}

/// Two ports fixed to the same arm of the same humanoid.
fn check_one_port_per_arm(
    procedure: &Procedure,
    specs: &[PortSpec],
    names: &[String],
) -> Result<(), Stop> {
    let fixed: Vec<_> = procedure
        .ports
        .iter()
        .filter(|p| !p.humanoid_open && !p.arm_open)
        .collect();
    for (a, pa) in fixed.iter().enumerate() {
        for pb in &fixed[a + 1..] {
            if (pa.humanoid, pa.arm) != (pb.humanoid, pb.arm) {
                continue;
            }
            // Name the goal's field: the later port when both are in the goal.
            let spec = specs
                .iter()
                .rposition(|s| s.id as usize == pb.id || s.id as usize == pa.id);
            let field = spec.map_or("ports".to_string(), |i| format!("ports[{i}].arm"));
            let who = names
                .get(pa.humanoid)
                .cloned()
                .unwrap_or_else(|| format!("humanoid {}", pa.humanoid));
            return Err(Stop::bad(format!(
                "{field}: ports {} and {} are both on the {} arm of {who} (one port per arm)",
                pa.id, pb.id, pa.arm
            )));
        }
    }
    Ok(())
}

/// Methods other than every-port take the procedure's assignment: refuse open slots.
fn check_open_slots(procedure: &Procedure, specs: &[PortSpec], method: Method) -> Result<(), Stop> {
    if method == Method::EveryPort {
        return Ok(());
    }
    let open = procedure
        .ports
        .iter()
        .find(|p| p.humanoid_open || p.arm_open);
    let Some(p) = open else { return Ok(()) };
    let slot = if p.humanoid_open { "humanoid" } else { "arm" };
    let field = match specs.iter().position(|s| s.id as usize == p.id) {
        Some(i) => format!("ports[{i}].{slot}"),
        None => format!("procedure ('{}' port {} {slot}: any)", procedure.name, p.id),
    };
    Err(Stop::bad(format!(
        "{field}: empty leaves port {}'s {slot} to the planner, but method '{method}' cannot choose (use every-port, or give the {slot})",
        p.id
    )))
}

/// Replace sampled targets by the goal's explicit ones (world frame at the default table height;
/// `rcm` is the port's RCM for them); the fields were checked by [`check`].
pub fn apply_tip_targets(
    specs: &[PortSpec],
    procedure: &Procedure,
    opt: &mut TaskTargets,
    eval: &mut TaskTargets,
    opt_n: usize,
) -> Result<(), Stop> {
    for (i, s) in specs.iter().enumerate() {
        let poses = &s.tip_targets.poses;
        if poses.is_empty() {
            continue;
        }
        let id = s.id as usize;
        let rcm: Vector3<f64> =
            vector_from_point(&s.rcm).map_err(|e| Stop::bad(format!("ports[{i}].rcm: {e}")))?;
        let tool = procedure
            .tool_of(id)
            .map_err(|e| Stop::bad(format!("ports[{i}].id: {e}")))?;
        let mut targets = Vec::with_capacity(poses.len());
        for (k, p) in poses.iter().enumerate() {
            let tip = iso_from_pose(p)
                .map_err(|e| Stop::bad(format!("ports[{i}].tip_targets[{k}]: {e}")))?;
            let world_from_t0 = rcm_candidates(tool, &tip, &rcm, &RcmOptions::default())
                .into_iter()
                .map(|c| c.world_from_t0)
                .collect();
            targets.push(Target {
                world_from_tip: tip,
                world_from_t0,
            });
        }
        for (set, n) in [(&mut *eval, usize::MAX), (&mut *opt, opt_n)] {
            if let Some(pt) = set.ports.iter_mut().find(|p| p.port == id) {
                pt.rcm = rcm;
                pt.targets = targets.iter().take(n).cloned().collect();
            }
        }
    }
    Ok(())
}

/// The optimisation and evaluation targets of a checked goal.
pub fn targets(
    g: &PlanPlacementGoal,
    c: &Checked,
    opt_n: usize,
) -> Result<(TaskTargets, TaskTargets), Stop> {
    let gen = ConeTargets::default();
    let sample = |n, seed| {
        gen.generate(&c.procedure, n, seed)
            .map_err(|e| Stop::bad(format!("procedure: {e}")))
    };
    let mut eval = sample(c.n, g.seed)?;
    let mut opt = sample(opt_n, g.seed ^ OPTIMIZATION_SALT)?;
    apply_tip_targets(&g.ports, &c.procedure, &mut opt, &mut eval, opt_n)?;
    Ok((opt, eval))
}
