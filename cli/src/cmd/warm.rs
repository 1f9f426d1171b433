//! `trocar place --warm-from FILE`: the warm start read back from a previous `trocar place --json`
//! (its table height, and per humanoid the robot, base, mounts, ports and worst-port score).

use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::path::Path;
use trocar::placement::every_port::{WarmHumanoid, WarmStart};
use trocar::placement::mount::Mount;
use trocar::robot::Side;
use trocar::task::base_region::BasePose;

/// The warm start of the plan in `path` (a `trocar place --json` output).
pub fn read(path: &Path) -> Result<WarmStart> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a `trocar place --json` output", path.display()))?;
    parse(&v).with_context(|| format!("--warm-from {}", path.display()))
}

/// The warm start of a `trocar place --json` value.
pub fn parse(v: &Value) -> Result<WarmStart> {
    if v["status"] != "feasible" {
        bail!("status: the previous plan is not feasible, so it cannot be a warm start");
    }
    let table_height = number(&v["table_height"], "table_height")?;
    let Some(hs) = v["humanoids"].as_array().filter(|h| !h.is_empty()) else {
        bail!("humanoids: expected a non-empty list");
    };
    let humanoids = hs
        .iter()
        .enumerate()
        .map(|(i, h)| humanoid(h, &format!("humanoids[{i}]")))
        .collect::<Result<Vec<_>>>()?;
    Ok(WarmStart {
        table_height,
        humanoids,
    })
}

fn humanoid(h: &Value, at: &str) -> Result<WarmHumanoid> {
    let robot = h["robot"]
        .as_str()
        .with_context(|| format!("{at}.robot: expected a robot name"))?
        .to_string();
    let b = &h["base"];
    let base = BasePose {
        x: number(&b["x"], &format!("{at}.base.x"))?,
        y: number(&b["y"], &format!("{at}.base.y"))?,
        z: number(&b["z"], &format!("{at}.base.z"))?,
        yaw: number(&b["yaw"], &format!("{at}.base.yaw"))?,
    };
    let mounts = [
        mount(&h["mounts"]["left"], &format!("{at}.mounts.left"))?,
        mount(&h["mounts"]["right"], &format!("{at}.mounts.right"))?,
    ];
    let Some(ps) = h["ports"].as_array() else {
        bail!("{at}.ports: expected a list");
    };
    let ports =
        ps.iter()
            .enumerate()
            .map(|(k, p)| {
                let id = p["port"].as_u64().filter(|&id| id >= 1).with_context(|| {
                    format!("{at}.ports[{k}].port: expected a port id (1, 2, …)")
                })?;
                let side = match p["arm"].as_str() {
                    Some("left") => Side::Left,
                    Some("right") => Side::Right,
                    _ => bail!("{at}.ports[{k}].arm: expected \"left\" or \"right\""),
                };
                Ok((id as usize, side))
            })
            .collect::<Result<Vec<_>>>()?;
    let worst = match &h["score"] {
        Value::Null => None,
        s => Some(number(s, &format!("{at}.score"))?),
    };
    Ok(WarmHumanoid {
        robot,
        base,
        mounts,
        ports,
        worst,
    })
}

fn mount(m: &Value, at: &str) -> Result<Mount> {
    let triple = |key: &str| -> Result<[f64; 3]> {
        let Some(a) = m[key].as_array().filter(|a| a.len() == 3) else {
            bail!("{at}.{key}: expected three numbers");
        };
        let mut out = [0.0; 3];
        for (k, x) in a.iter().enumerate() {
            out[k] = number(x, &format!("{at}.{key}[{k}]"))?;
        }
        Ok(out)
    };
    let [roll, pitch, yaw] = triple("rpy")?;
    Ok(Mount {
        roll,
        pitch,
        yaw,
        translation: triple("translation")?,
    })
}

fn number(v: &Value, at: &str) -> Result<f64> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => bail!("{at}: expected a finite number"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn plan() -> Value {
        json!({
            "status": "feasible",
            "table_height": 0.8,
            "humanoids": [{
                "robot": "g1",
                "base": {"x": -0.2, "y": 0.4, "z": 0.79, "yaw": -1.5},
                "mounts": {
                    "left": {"rpy": [0.0, 0.5, 0.0], "translation": [0.0, 0.0, 0.0]},
                    "right": {"rpy": [0.0, 0.0, 0.0], "translation": [0.0, 0.0, 0.0]},
                },
                "score": 0.9,
                "ports": [{"port": 2, "arm": "left"}, {"port": 1, "arm": "right"}],
            }],
        })
    }

    #[test]
    fn a_place_output_reads_back() {
        let w = parse(&plan()).unwrap();
        assert_eq!(w.table_height, 0.8);
        let h = &w.humanoids[0];
        assert_eq!(h.robot, "g1");
        assert_eq!(h.base.yaw, -1.5);
        assert_eq!(h.mounts[0].pitch, 0.5);
        assert_eq!(h.ports, vec![(2, Side::Left), (1, Side::Right)]);
        assert_eq!(h.worst, Some(0.9));
    }

    #[test]
    fn bad_fields_are_named() {
        let cases: [(&str, Value); 5] = [
            ("/status", json!("infeasible")),
            ("/table_height", json!("high")),
            ("/humanoids/0/base/yaw", Value::Null),
            ("/humanoids/0/mounts/left/rpy", json!([0.0, 1.0])),
            ("/humanoids/0/ports/1/arm", json!("middle")),
        ];
        let names = [
            "status",
            "table_height",
            "humanoids[0].base.yaw",
            "humanoids[0].mounts.left.rpy",
            "humanoids[0].ports[1].arm",
        ];
        for ((ptr, bad), name) in cases.into_iter().zip(names) {
            let mut v = plan();
            *v.pointer_mut(ptr).unwrap() = bad;
            let e = parse(&v).unwrap_err().to_string();
            assert!(e.starts_with(name), "{ptr}: {e}");
        }
    }
}
