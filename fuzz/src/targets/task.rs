//! The task files: procedure YAML ([`procedure`]), tool YAML ([`tool`]) and placement options
//! ([`plan_options`], the placement node's `plan.options_file`).

use crate::targets::Outcome;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use trocar::placement::method::PlanOptions;
use trocar::robot::Footprint;
use trocar::task::base_region::BaseRegion;
use trocar::task::procedure::{procedures_dir, Procedure};
use trocar::task::rcm::{rcm_candidates, RcmOptions};
use trocar::task::targets::{sample_targets, SampleOptions};
use trocar::task::tool::Tool;

fn text(data: &[u8]) -> Result<&str, String> {
    std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))
}

/// A procedure YAML (as if in `config/procedures/`, so relative tool paths resolve as there), then
/// placed at its table heights, its base region gridded and a few targets sampled per port.
pub fn procedure(data: &[u8]) -> Outcome {
    let path = procedures_dir().join("fuzz.yaml");
    let p = Procedure::from_yaml(text(data)?, &path).map_err(|e| e.to_string())?;
    let t = &p.table;
    for h in [t.default_height, t.height_range[0], t.height_range[1]] {
        let placed = p.placed(h).map_err(|e| e.to_string())?;
        for port in &placed.ports {
            let tool = p.tool_of(port.id).map_err(|e| e.to_string())?;
            let opts = SampleOptions {
                n: 4,
                seed: 1,
                rcm: RcmOptions { roll_samples: 2 },
            };
            std::hint::black_box(
                sample_targets(&port.cone, tool, &opts).map_err(|e| e.to_string())?,
            );
        }
        let footprint = Footprint {
            length: 0.3,
            width: 0.5,
            x_offset: 0.0,
        };
        let region =
            BaseRegion::from_procedure(&p, h, footprint, [0.9, 1.1]).map_err(|e| e.to_string())?;
        let cells = region.grid(0.25, &[0.0, 1.5]).map_err(|e| e.to_string())?;
        std::hint::black_box(cells.len());
    }
    std::hint::black_box((p.humanoid_count(), p.humanoid_ports()));
    for robots in 1..=2 {
        std::hint::black_box(p.assignments(robots, true).ok());
    }
    Ok(())
}

/// A tool YAML, then its kinematics and RCM inversion at a few tip targets.
pub fn tool(data: &[u8]) -> Outcome {
    let tool = Tool::from_yaml(text(data)?, std::path::Path::new("fuzz_tool.yaml"))
        .map_err(|e| e.to_string())?;
    let q = vec![0.0; tool.dof()];
    std::hint::black_box(tool.t0_from_tip(&q).map_err(|e| e.to_string())?);
    std::hint::black_box((
        tool.shaft_end_depth(),
        tool.safe_tip_distance(),
        tool.wrist().map(trocar::task::tool::Wrist::reach),
    ));
    let rcm = Vector3::new(0.0, 0.0, 0.1);
    for (z, a) in [(0.0, 0.0), (-0.1, 0.3), (0.05, 2.0)] {
        let tip = Isometry3::from_parts(
            Translation3::new(0.02, 0.01, z),
            UnitQuaternion::from_euler_angles(a, 0.2, -a),
        );
        let c = rcm_candidates(&tool, &tip, &rcm, &RcmOptions { roll_samples: 4 });
        std::hint::black_box(c);
    }
    Ok(())
}

/// Placement options YAML.
pub fn plan_options(data: &[u8]) -> Outcome {
    let o = PlanOptions::from_yaml(text(data)?).map_err(|e| e.to_string())?;
    o.grid.validate().map_err(|e| e.to_string())?;
    Ok(())
}
