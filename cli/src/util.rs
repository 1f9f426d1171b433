//! Shared CLI helpers: loading robots, parsing number lists, printing JSON.

use anyhow::{bail, Context, Result};
use std::sync::Arc;
use trocar::robot::{resolve_robot, Robot};

/// Load a robot by name (`robots/<name>/robot.yaml`) or by path to a robot.yaml / its directory.
pub fn load_robot(name_or_path: &str) -> Result<Arc<Robot>> {
    let path = resolve_robot(name_or_path)?;
    let robot = Robot::load(&path).with_context(|| format!("loading robot '{name_or_path}'"))?;
    Ok(Arc::new(robot))
}

/// Parse `a,b,c` into finite numbers; `what` names the argument in errors.
pub fn parse_list(s: &str, what: &str) -> Result<Vec<f64>> {
    let mut v = Vec::new();
    for (i, part) in s.split(',').enumerate() {
        let part = part.trim();
        let x: f64 = part
            .parse()
            .with_context(|| format!("{what}: item {} ('{part}') is not a number", i + 1))?;
        if !x.is_finite() {
            bail!("{what}: item {} is not finite ({part})", i + 1);
        }
        v.push(x);
    }
    Ok(v)
}

pub fn print_json(v: &serde_json::Value) {
    println!(
        "{}",
        serde_json::to_string_pretty(v).expect("JSON value serializes")
    );
}

/// Round for readable output without losing what matters (1e-12).
pub fn r12(x: f64) -> f64 {
    (x * 1e12).round() / 1e12
}

/// Refuse a count past its documented bound, naming the argument and the bound (a count given
/// without end would abort on allocation or run without end).
pub fn at_most(what: &str, value: u64, max: u64) -> Result<()> {
    if value > max {
        bail!("{what}: {value} is more than the maximum {max}");
    }
    Ok(())
}
