//! `trocar bound`: the position-only bound of the worst port's reach over every admissible stance
//! (map-free; see `trocar::placement::bound`), to tell a planner's shortfall from the stance model's.

use crate::cmd::place::{sample_targets, MAX_TARGETS};
use crate::util::{at_most, load_robot, print_json};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;
use trocar::placement::bound::{position_bound, BoundOptions};
use trocar::placement::method::check_robots;
use trocar::task::procedure::Procedure;

#[derive(Args)]
pub struct BoundArgs {
    /// Procedure name (config/procedures/<name>.yaml) or path to a procedure YAML.
    #[arg(long)]
    pub procedure: String,
    /// One robot per humanoid of the procedure, comma-separated (names under robots/ or paths).
    #[arg(long)]
    pub robots: String,
    /// Tool-tip targets per port (an independent sample: seed below).
    #[arg(long, default_value_t = 200)]
    pub samples: usize,
    /// Seed of the targets.
    #[arg(long, default_value_t = 0xb0)]
    pub seed: u64,
    /// Bound options (YAML or JSON; see `trocar::placement::bound::BoundOptions`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: BoundArgs) -> Result<()> {
    let t = Instant::now();
    let procedure = Procedure::load_named(&a.procedure)?;
    let names: Vec<&str> = a
        .robots
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if names.is_empty() {
        bail!("--robots: give one robot per humanoid, comma-separated");
    }
    check_robots(&procedure, names.len())?;
    if a.samples == 0 {
        bail!("--samples must be positive");
    }
    at_most("--samples", a.samples as u64, MAX_TARGETS)?;
    let opts: BoundOptions = match &a.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            BoundOptions::from_yaml(&text)
                .with_context(|| format!("{}: invalid bound options", p.display()))?
        }
        None => BoundOptions::default(),
    };
    let robots = names
        .iter()
        .map(|n| load_robot(n))
        .collect::<Result<Vec<_>>>()?;
    let refs: Vec<&trocar::robot::Robot> = robots.iter().map(std::convert::AsRef::as_ref).collect();
    let (_, targets) = sample_targets(&procedure, a.samples, 1, a.seed)?;
    let bounds = position_bound(&procedure, &refs, &targets, &opts)?;
    let seconds = t.elapsed().as_secs_f64();
    if a.json {
        print_json(&json!({
            "procedure": procedure.name,
            "robots": names,
            "samples": a.samples,
            "seed": a.seed,
            "options": opts,
            "assignments": bounds,
            "seconds": seconds,
        }));
        return Ok(());
    }
    let Some(best) = bounds.first() else {
        bail!("no assignment of the ports to the robots' arms");
    };
    println!(
        "{} ({}): position-only bound of the worst port {:.1}% over {} assignment(s), {} targets per port",
        procedure.name,
        names.join(", "),
        100.0 * best.worst,
        bounds.len(),
        a.samples
    );
    for h in &best.humanoids {
        let ports: Vec<String> = h
            .ports
            .iter()
            .map(|p| format!("port {} ({}) {:.1}%", p.port, p.arm, 100.0 * p.reach))
            .collect();
        let at = h.base.map_or("no stance".to_string(), |b| {
            format!(
                "base x {:.3} y {:.3} yaw {:.1}°, table {:.2} m",
                b.x,
                b.y,
                b.yaw.to_degrees(),
                h.table_height
            )
        });
        println!(
            "  humanoid {} ({}): worst {:.1}% ({}) at {at}; {} of {} stances verified{}",
            h.humanoid,
            h.robot,
            100.0 * h.worst,
            ports.join(", "),
            h.verified,
            h.stances,
            if h.proven {
                ""
            } else {
                " (budget spent: not proven)"
            }
        );
    }
    println!("{seconds:.1} s");
    Ok(())
}
