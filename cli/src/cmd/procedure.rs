//! `trocar procedure list | show | sample`.

use crate::util::{at_most, print_json};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use nalgebra::Vector3;
use serde_json::{json, Value};
use trocar::geometry::xyz_quat;
use trocar::task::cone::{uniformity_chi2, Chi2, Cone};
use trocar::task::procedure::{list_procedures, resolve_procedure, Procedure};
use trocar::task::rcm::RcmOptions;
use trocar::task::targets::{sample_targets, CandidateStats, SampleOptions};
use trocar::task::tool::{Tool, ToolKind};

#[derive(Subcommand)]
pub enum ProcedureCmd {
    /// The procedures in config/procedures (name, ports, description).
    List {
        #[arg(long)]
        json: bool,
    },
    /// Ports, RCM points (table frame and world at a table height), tools, robot/arm assignment, cone volumes.
    Show(ShowArgs),
    /// Sample tool-tip targets in a port's cone and invert each to its RCM-compliant tool-base poses.
    Sample(SampleArgs),
}

#[derive(Args)]
pub struct ShowArgs {
    /// Procedure name (config/procedures/<name>.yaml) or path to a procedure YAML.
    procedure: String,
    /// Table height (m) for the world-frame values; default: the procedure's default height.
    #[arg(long)]
    table_height: Option<f64>,
    #[arg(long)]
    json: bool,
}

/// Most targets of one `sample`, roll samples per target, and candidates (their product).
const MAX_COUNT: u64 = 1_000_000;
const MAX_ROLL_SAMPLES: u64 = 360;
const MAX_CANDIDATES: u64 = 2_000_000;

#[derive(Args)]
pub struct SampleArgs {
    /// Procedure name or path to a procedure YAML.
    procedure: String,
    /// Port id (1-based, as listed by `procedure show`).
    #[arg(long)]
    port: usize,
    /// Number of tool-tip targets (at most 10⁶, and count × roll samples at most 2·10⁶).
    #[arg(short = 'n', long = "count", default_value_t = 10_000)]
    n: usize,
    /// Write targets, candidates and statistics as JSON to this file.
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Samples of the free tool-base roll about the shaft (wristed tools; at most 360).
    #[arg(long, default_value_t = RcmOptions::default().roll_samples)]
    roll_samples: usize,
    /// Table height (m); default: the procedure's default height.
    #[arg(long)]
    table_height: Option<f64>,
    /// Print the summary (everything but the targets) as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(cmd: ProcedureCmd) -> Result<()> {
    match cmd {
        ProcedureCmd::List { json } => list(json),
        ProcedureCmd::Show(a) => show(a),
        ProcedureCmd::Sample(a) => sample(a),
    }
}

fn load(name: &str) -> Result<Procedure> {
    Ok(Procedure::load_named(name)?)
}

fn list(as_json: bool) -> Result<()> {
    let rows: Vec<Value> = list_procedures()
        .iter()
        .map(|name| {
            let path = resolve_procedure(name)
                .map(|p| p.display().to_string())
                .unwrap_or_default();
            match Procedure::load_named(name) {
                Ok(p) => json!({
                    "name": name,
                    "path": path,
                    "ports": p.ports.len(),
                    "humanoids": p.humanoid_count(),
                    "description": p.description,
                }),
                Err(e) => json!({ "name": name, "path": path, "error": e.to_string() }),
            }
        })
        .collect();
    if as_json {
        print_json(&json!({ "procedures": rows }));
    } else {
        for r in &rows {
            match r.get("error") {
                Some(e) => println!(
                    "{:20} error: {}",
                    r["name"].as_str().unwrap_or(""),
                    e.as_str().unwrap_or("")
                ),
                None => println!(
                    "{:20} {} ports, {} humanoids  {}",
                    r["name"].as_str().unwrap_or(""),
                    r["ports"],
                    r["humanoids"],
                    r["description"].as_str().unwrap_or("")
                ),
            }
        }
    }
    Ok(())
}

fn table_height(p: &Procedure, h: Option<f64>) -> Result<f64> {
    let h = h.unwrap_or(p.table.default_height);
    p.world_from_table(h).context("--table-height")?;
    Ok(h)
}

fn v3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn cone_json(cone: &Cone) -> Value {
    json!({
        "apex": v3(&cone.apex),
        "axis": v3(&cone.axis),
        "span_deg": cone.span().to_degrees(),
        "r_min": cone.r_min,
        "r_max": cone.r_max,
        "volume_cm3": cone.volume() * 1e6,
    })
}

fn tool_json(tool: &Tool) -> Value {
    let mut v = json!({
        "kind": tool.kind_name(),
        "dof": tool.dof(),
        "shaft_length": tool.shaft_length,
        "insertion_range": tool.insertion_range,
        "eps_rcm": tool.eps_rcm,
    });
    match &tool.kind {
        ToolKind::Endoscope {
            view_angle,
            roll_free,
        } => {
            v["view_angle_deg"] = json!(view_angle.to_degrees());
            v["roll_free"] = json!(roll_free);
        }
        ToolKind::Wristed(w) => {
            v["wrist"] = json!({
                "joints": ["pitch", "yaw", "roll"],
                "pitch_to_yaw": w.pitch_to_yaw,
                "yaw_to_roll": w.yaw_to_roll,
                "roll_to_tip": w.roll_to_tip,
                "lower": w.lower,
                "upper": w.upper,
            });
        }
    }
    v
}

fn show(a: ShowArgs) -> Result<()> {
    let p = load(&a.procedure)?;
    let h = table_height(&p, a.table_height)?;
    let placed = p.placed(h)?;
    let ports: Vec<Value> = p
        .ports
        .iter()
        .zip(&placed.ports)
        .map(|(t, w)| {
            json!({
                "id": t.id,
                "role": t.role.name(),
                "tool": t.tool,
                "tool_kind": p.tools[&t.tool].kind_name(),
                "humanoid": t.humanoid,
                "arm": t.arm.name(),
                "rcm_table": v3(&t.rcm),
                "rcm_world": v3(&w.rcm),
                "cone_table": cone_json(&t.cone),
                "cone_world": cone_json(&w.cone),
                "volume_cm3": t.cone.volume() * 1e6,
            })
        })
        .collect();
    let humanoids: Vec<Value> = p
        .humanoid_ports()
        .iter()
        .enumerate()
        .map(|(i, ids)| {
            let ports: Vec<Value> = ids
                .iter()
                .filter_map(|id| p.port(*id).ok())
                .map(|port| json!({ "id": port.id, "arm": port.arm.name() }))
                .collect();
            json!({ "humanoid": i, "ports": ports })
        })
        .collect();
    let tools: serde_json::Map<String, Value> = p
        .tools
        .iter()
        .map(|(k, t)| (k.clone(), tool_json(t)))
        .collect();
    let v = json!({
        "name": p.name,
        "description": p.description,
        "source": p.source.display().to_string(),
        "frame": "world",
        "table": {
            "height": h,
            "height_range": p.table.height_range,
            "default_height": p.table.default_height,
            "tilt_deg": p.table.tilt.to_degrees(),
            "tilt_convention": "positive = Trendelenburg (head down), negative = reverse Trendelenburg",
            "top": { "length": p.table.top.length, "width": p.table.top.width, "thickness": p.table.top.thickness },
            "world_from_table": xyz_quat(&placed.world_from_table),
        },
        "room": {
            "x": p.room.x, "y": p.room.y,
            "table_clearance": p.room.table_clearance, "robot_spacing": p.room.robot_spacing,
        },
        "patient": p.patient.iter().map(|b| b.name.clone()).collect::<Vec<_>>(),
        "ports": ports,
        "humanoids": humanoids,
        "tools": tools,
    });
    if a.json {
        print_json(&v);
        return Ok(());
    }
    println!("{}: {}", p.name, p.description);
    println!(
        "table height {h:.3} m (range {:?}), tilt {:+.1} deg ({}); world frame W",
        p.table.height_range,
        p.table.tilt.to_degrees(),
        if p.table.tilt > 0.0 {
            "Trendelenburg"
        } else {
            "reverse Trendelenburg"
        }
    );
    println!("port role        tool       robot arm    RCM in W (m)                 span   r_min..r_max (m)  volume (cm3)");
    for (t, w) in p.ports.iter().zip(&placed.ports) {
        println!(
            "{:>4} {:11} {:10} {:>5} {:6} [{:+.4}, {:+.4}, {:+.4}]  {:5.1}  {:.4}..{:.4}   {:8.1}",
            t.id,
            t.role.name(),
            t.tool,
            t.humanoid,
            t.arm.name(),
            w.rcm.x,
            w.rcm.y,
            w.rcm.z,
            t.cone.span().to_degrees(),
            t.cone.r_min,
            t.cone.r_max,
            t.cone.volume() * 1e6
        );
    }
    Ok(())
}

fn stats_json(s: &CandidateStats) -> Value {
    json!({
        "targets": s.targets,
        "candidates": s.candidates,
        "candidates_per_target": { "min": s.min, "max": s.max, "mean": s.mean, "histogram": s.histogram },
        "targets_without_candidate": s.without_candidate,
        "max_fk_position_error": s.max_fk_position_error,
        "max_fk_angle_error": s.max_fk_angle_error,
        "max_rcm_error": s.max_rcm_error,
        "candidates_out_of_range": s.out_of_range,
    })
}

fn chi2_json(c: &Chi2) -> Value {
    json!({ "chi2": c.statistic, "dof": c.dof, "p_value": c.p_value })
}

fn sample(a: SampleArgs) -> Result<()> {
    if a.n == 0 {
        bail!("-n/--count must be at least 1");
    }
    if a.roll_samples == 0 {
        bail!("--roll-samples must be at least 1");
    }
    at_most("-n/--count", a.n as u64, MAX_COUNT)?;
    at_most("--roll-samples", a.roll_samples as u64, MAX_ROLL_SAMPLES)?;
    at_most(
        "-n/--count × --roll-samples",
        a.n as u64 * a.roll_samples as u64,
        MAX_CANDIDATES,
    )?;
    let p = load(&a.procedure)?;
    let h = table_height(&p, a.table_height)?;
    let port = p.port(a.port)?;
    let tool = &p.tools[&port.tool];
    let placed = p.placed(h)?;
    let wport = placed
        .ports
        .iter()
        .find(|w| w.id == a.port)
        .context("placed port missing")?;
    let opts = SampleOptions {
        n: a.n,
        seed: a.seed,
        rcm: RcmOptions {
            roll_samples: a.roll_samples,
        },
    };
    let set = sample_targets(&wport.cone, tool, &opts)
        .with_context(|| format!("port {} of {}", a.port, p.name))?;
    let positions: Vec<Vector3<f64>> = set
        .targets
        .iter()
        .map(|t| t.world_from_tip.translation.vector)
        .collect();
    let u = uniformity_chi2(&wport.cone, &positions, 10, 10, 8);
    let mut doc = json!({
        "procedure": p.name,
        "port": a.port,
        "role": port.role.name(),
        "tool": port.tool,
        "tool_kind": tool.kind_name(),
        "humanoid": port.humanoid,
        "arm": port.arm.name(),
        "frame": "world",
        "table_height": h,
        "seed": a.seed,
        "n": a.n,
        "roll_samples": a.roll_samples,
        "rcm": v3(&wport.rcm),
        "cone": cone_json(&wport.cone),
        "pose_format": "x,y,z,qx,qy,qz,qw",
        "stats": stats_json(&set.stats),
        "uniformity": {
            "depth_shells": chi2_json(&u.depth_shells),
            "angular_rings": chi2_json(&u.angular_rings),
            "azimuth_sectors": chi2_json(&u.azimuth_sectors),
            "shells_by_rings": chi2_json(&u.shells_by_rings),
            "outside": u.outside,
        },
    });
    if let Some(out) = &a.out {
        let targets: Vec<Value> = set
            .targets
            .iter()
            .map(|t| {
                let cands: Vec<Value> = t
                    .candidates
                    .iter()
                    .map(|c| {
                        json!({
                            "world_from_t0": xyz_quat(&c.world_from_t0),
                            "joints": c.joints,
                            "insertion": c.insertion,
                            "rcm_error": c.rcm_error,
                            "roll": c.roll,
                        })
                    })
                    .collect();
                json!({ "world_from_tip": xyz_quat(&t.world_from_tip), "candidates": cands })
            })
            .collect();
        let mut full = doc.clone();
        full["targets"] = Value::Array(targets);
        let text = serde_json::to_string(&full).context("serializing targets")?;
        std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
        doc["out"] = json!(out.display().to_string());
    }
    if a.json {
        print_json(&doc);
        return Ok(());
    }
    let s = &set.stats;
    println!(
        "{} port {} ({} {}, humanoid {} {} arm), table height {h:.3} m: {} targets, seed {}",
        p.name,
        a.port,
        port.role.name(),
        port.tool,
        port.humanoid,
        port.arm.name(),
        s.targets,
        a.seed
    );
    println!(
        "candidates per target: min {} max {} mean {:.3}; {} targets without candidate; {} candidates",
        s.min, s.max, s.mean, s.without_candidate, s.candidates
    );
    println!(
        "verification: max FK error {:.3e} m / {:.3e} rad, max |g_rcm| {:.3e} m, {} out of range",
        s.max_fk_position_error, s.max_fk_angle_error, s.max_rcm_error, s.out_of_range
    );
    println!(
        "uniformity chi2 (p): depth shells {:.1} ({:.3}), angular rings {:.1} ({:.3}), azimuth {:.1} ({:.3}), shells x rings {:.1} ({:.3})",
        u.depth_shells.statistic,
        u.depth_shells.p_value,
        u.angular_rings.statistic,
        u.angular_rings.p_value,
        u.azimuth_sectors.statistic,
        u.azimuth_sectors.p_value,
        u.shells_by_rings.statistic,
        u.shells_by_rings.p_value
    );
    if let Some(out) = &a.out {
        println!("wrote {}", out.display());
    }
    Ok(())
}
