//! The request handling of `port_planner` (its `main.rs` is the ROS side): a `PortTargets` message
//! or `PlanToolBase` request → RCM-compliant tool-base poses, or why the message is refused; the
//! node's parameters and limits.

use nalgebra::{Isometry3, Vector3};
use ros2_client::ParameterValue as V;
use std::collections::BTreeMap;
use trocar::task::rcm::{g_rcm, insertion, rcm_candidates, RcmOptions};
use trocar::task::tool::{list_tools, Tool, ToolKind};
use trocar_msgs::{
    geometry_msgs::PoseArray,
    msg::{PortTargets, ToolBaseTargets},
};
use trocar_node::convert::{iso_from_pose, pose_from_iso, vector_from_point};
use trocar_node::params::{ParamSpec, Params};
use trocar_node::runtime::BoxError;

/// Largest roll sample count accepted per request.
pub const MAX_ROLL_SAMPLES: u32 = 360;
/// Longest tool name looked up.
pub const MAX_NAME_BYTES: usize = 64;
/// Longest reason repeated per target of a refused message.
pub const MAX_REASON_CHARS: usize = 512;

/// `s` cut to [`MAX_NAME_BYTES`] characters (with "…" when cut), for messages.
fn shown(s: &str) -> String {
    cut(s, MAX_NAME_BYTES)
}

fn cut(s: &str, n: usize) -> String {
    match s.char_indices().nth(n) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

/// The node's parameters.
pub fn specs() -> Vec<ParamSpec> {
    vec![
        ParamSpec::new(
            "roll_samples",
            V::Integer(12),
            "roll angles about the shaft per wristed-tool target (requests with 0 use this)",
        ),
        ParamSpec::new(
            "max_targets",
            V::Integer(5000),
            "largest number of tip targets per message",
        ),
        ParamSpec::new(
            "max_output_poses",
            V::Integer(3500),
            "largest number of tool-base poses per result (56 B each: 3500 = 196 kB)",
        ),
    ]
}

/// The limits of the node's parameters, checked.
pub fn limits(p: &Params) -> Result<Limits, BoxError> {
    let limits = Limits {
        roll_samples: u32::try_from(p.u64("roll_samples")?)?,
        max_targets: p.u64("max_targets")? as usize,
        max_output_poses: p.u64("max_output_poses")? as usize,
    };
    if limits.roll_samples == 0 || limits.roll_samples > MAX_ROLL_SAMPLES {
        return Err(format!("parameter roll_samples must be in 1..={MAX_ROLL_SAMPLES}").into());
    }
    Ok(limits)
}

/// The node's limits (parameters `roll_samples`, `max_targets`, `max_output_poses`).
pub struct Limits {
    pub roll_samples: u32,
    pub max_targets: usize,
    pub max_output_poses: usize,
}

/// Tools loaded by name, once.
#[derive(Default)]
pub struct Tools(BTreeMap<String, Tool>);

impl Tools {
    pub fn get(&mut self, name: &str) -> Result<&Tool, String> {
        if name.trim().is_empty() {
            return Err(format!(
                "tool is empty (known: {})",
                list_tools().join(", ")
            ));
        }
        if !self.0.contains_key(name) {
            // Only names: a request must not make the node read arbitrary paths.
            if name.len() > MAX_NAME_BYTES
                || name.contains('/')
                || name.contains('\\')
                || name.contains("..")
            {
                return Err(format!(
                    "tool '{}' is not a tool name (known: {})",
                    shown(name),
                    list_tools().join(", ")
                ));
            }
            let tool = Tool::load_named(name).map_err(|e| e.to_string())?;
            self.0.insert(name.to_string(), tool);
        }
        Ok(&self.0[name])
    }
}

/// Why a tip target has no RCM-compliant tool-base pose.
fn why_not(tool: &Tool, tip: &Isometry3<f64>, rcm: &Vector3<f64>) -> String {
    let [s0, s1] = tool.insertion_range;
    if (tip.translation.vector - rcm).norm() < 1e-6 {
        return "the tip target is at the RCM".into();
    }
    match &tool.kind {
        ToolKind::Endoscope { .. } => {
            let Ok(t0_from_tip) = tool.t0_from_tip(&[]) else {
                return "tool kinematics failed".into();
            };
            let t0 = tip * t0_from_tip.inverse();
            let err = g_rcm(&t0, rcm).norm();
            let s = insertion(&t0, rcm);
            if err > tool.eps_rcm {
                format!(
                    "the endoscope's shaft misses the RCM by {:.1} mm (tolerance {:.1} mm): a rigid scope's tip \
                     must look along the line from the RCM",
                    err * 1e3,
                    tool.eps_rcm * 1e3
                )
            } else {
                format!("outside the insertion range: insertion {s:.3} m, allowed [{s0}, {s1}] m")
            }
        }
        ToolKind::Wristed(w) => {
            let x = tip.rotation * Vector3::x();
            let p_yaw = tip.translation.vector - x * w.yaw_to_tip();
            let d = (p_yaw - rcm).norm();
            let [lo, hi] = tool.shaft_end_depth();
            let (lo, hi) = ((lo - w.pitch_to_yaw).max(0.0), hi + w.pitch_to_yaw);
            if d < lo || d > hi {
                format!(
                    "outside the insertion range: the wrist is {d:.3} m from the RCM, the insertion range \
                     [{s0}, {s1}] m allows {lo:.3} to {hi:.3} m"
                )
            } else {
                "outside the wrist's reach: no pitch/yaw/roll within the joint limits gives this tip \
                 orientation with the shaft through the RCM"
                    .into()
            }
        }
    }
}

/// The tool-base targets of one port, or why the whole message is refused.
pub fn plan(
    tools: &mut Tools,
    t: &PortTargets,
    roll_samples: u32,
    limits: &Limits,
) -> Result<ToolBaseTargets, String> {
    let roll_samples = if roll_samples == 0 {
        limits.roll_samples
    } else {
        roll_samples
    };
    if roll_samples > MAX_ROLL_SAMPLES {
        return Err(format!(
            "roll_samples {roll_samples} exceeds the limit of {MAX_ROLL_SAMPLES}"
        ));
    }
    let tool = tools.get(&t.tool)?.clone();
    let rcm = vector_from_point(&t.rcm).map_err(|e| format!("rcm: {e}"))?;
    let n = t.tip_targets.poses.len();
    if n == 0 {
        return Err("tip_targets is empty: no targets to plan".into());
    }
    if n > limits.max_targets {
        return Err(format!(
            "{n} tip targets exceed the limit of {} per message (parameter max_targets): split them",
            limits.max_targets
        ));
    }
    let opts = RcmOptions {
        roll_samples: roll_samples as usize,
    };
    let mut out = ToolBaseTargets {
        header: t.header.clone(),
        port: t.port,
        tool_base_poses: PoseArray {
            header: t.header.clone(),
            poses: Vec::new(),
        },
        target_index: Vec::new(),
        target_valid: Vec::with_capacity(n),
        target_reason: Vec::with_capacity(n),
    };
    for (i, p) in t.tip_targets.poses.iter().enumerate() {
        let reason = match iso_from_pose(p) {
            Err(e) => e.to_string(),
            Ok(tip) => {
                let cands = rcm_candidates(&tool, &tip, &rcm, &opts);
                if cands.is_empty() {
                    why_not(&tool, &tip, &rcm)
                } else {
                    if out.tool_base_poses.poses.len() + cands.len() > limits.max_output_poses {
                        return Err(format!(
                            "the result would exceed the limit of {} tool-base poses (parameter max_output_poses; \
                             {} targets × up to {} candidates): send fewer targets or fewer roll_samples",
                            limits.max_output_poses,
                            n,
                            2 * roll_samples.max(1)
                        ));
                    }
                    for c in &cands {
                        out.tool_base_poses
                            .poses
                            .push(pose_from_iso(&c.world_from_t0));
                        out.target_index.push(i as u32);
                    }
                    String::new()
                }
            }
        };
        out.target_valid.push(reason.is_empty());
        out.target_reason.push(reason);
    }
    Ok(out)
}

/// A result for a refused topic message: every target invalid with the reason.
pub fn refused(t: &PortTargets, why: &str) -> ToolBaseTargets {
    let n = t.tip_targets.poses.len();
    ToolBaseTargets {
        header: t.header.clone(),
        port: t.port,
        tool_base_poses: PoseArray {
            header: t.header.clone(),
            poses: Vec::new(),
        },
        target_index: Vec::new(),
        target_valid: vec![false; n.min(100_000)],
        // A refusal repeats its reason per target: bounded, so a long name cannot multiply.
        target_reason: vec![cut(why, MAX_REASON_CHARS); n.min(100_000)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_msgs::geometry_msgs::Pose;

    /// Found by fuzzing: a 60 kB tool name was echoed into the reason of each of 100 000 targets
    /// of a refused message (6 GB for one request).
    #[test]
    fn long_tool_names_are_refused_short_and_refusals_stay_small() {
        let t = PortTargets {
            tool: "x".repeat(60_000),
            tip_targets: PoseArray {
                poses: vec![Pose::default(); 100_000],
                ..Default::default()
            },
            ..Default::default()
        };
        let limits = Limits {
            roll_samples: 12,
            max_targets: 5000,
            max_output_poses: 3500,
        };
        let why = plan(&mut Tools::default(), &t, 0, &limits).unwrap_err();
        assert!(
            why.contains("is not a tool name") && why.len() < 1000,
            "{}",
            why.len()
        );
        let out = refused(&t, &"y".repeat(60_000));
        assert_eq!(out.target_reason.len(), 100_000);
        assert!(out
            .target_reason
            .iter()
            .all(|r| r.chars().count() == MAX_REASON_CHARS + 1));
    }
}
