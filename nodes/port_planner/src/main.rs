//! `port_planner`: tool-tip targets of a port → RCM-compliant tool-base poses (tool inverse kinematics
//! through the remote centre of motion, `trocar::task::rcm`), with per-target validity and reasons.
//!
//! - subscribes `~/port_targets` (`trocar_msgs/PortTargets`), publishes one `~/tool_base_targets`
//!   (`trocar_msgs/ToolBaseTargets`, reliable, transient-local depth 10) per message received — also for
//!   bad input, then with every target invalid and the reason (and a warning on `/rosout`);
//! - serves `~/plan_tool_base` (`trocar_msgs/PlanToolBase`): the same as request/response, with
//!   `success = false` and a message for bad input.
//!
//! Per-target reasons: non-finite pose, non-unit quaternion, outside the insertion range (with the
//! distances), outside the wrist's reach, endoscope line of sight missing the RCM. Limits (named in the
//! refusal): `max_targets` tip targets per message, `max_output_poses` tool-base poses per result (56 B
//! each, so a result stays well below the ~1 MB that Fast DDS's default socket buffers pass).

use nalgebra::{Isometry3, Vector3};
use ros2_client::ParameterValue as V;
use std::cell::RefCell;
use std::collections::BTreeMap;
use trocar::task::rcm::{g_rcm, insertion, rcm_candidates, RcmOptions};
use trocar::task::tool::{list_tools, Tool, ToolKind};
use trocar_msgs::{
    geometry_msgs::PoseArray,
    msg::{PortTargets, ToolBaseTargets},
    qos,
    srv::{PlanToolBase, PlanToolBaseResponse},
    NodeExt,
};
use trocar_node::convert::{iso_from_pose, pose_from_iso, vector_from_point};
use trocar_node::params::ParamSpec;
use trocar_node::runtime::BoxError;
use trocar_node::RosNode;

const NODE: &str = "port_planner";
/// Largest roll sample count accepted per request.
const MAX_ROLL_SAMPLES: u32 = 360;

fn specs() -> Vec<ParamSpec> {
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

struct Limits {
    roll_samples: u32,
    max_targets: usize,
    max_output_poses: usize,
}

/// Tools loaded by name, once.
#[derive(Default)]
struct Tools(BTreeMap<String, Tool>);

impl Tools {
    fn get(&mut self, name: &str) -> Result<&Tool, String> {
        if name.trim().is_empty() {
            return Err(format!(
                "tool is empty (known: {})",
                list_tools().join(", ")
            ));
        }
        if !self.0.contains_key(name) {
            // Only names: a request must not make the node read arbitrary paths.
            if name.contains('/') || name.contains('\\') || name.contains("..") {
                return Err(format!(
                    "tool '{name}' is not a tool name (known: {})",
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
fn plan(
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
fn refused(t: &PortTargets, why: &str) -> ToolBaseTargets {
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
        target_reason: vec![why.to_string(); n.min(100_000)],
    }
}

fn main() {
    trocar_node::runtime::main_with(NODE, run);
}

fn run() -> Result<(), BoxError> {
    let mut ros = RosNode::start(NODE, &specs())?;
    let p = &ros.params;
    let limits = Limits {
        roll_samples: u32::try_from(p.u64("roll_samples")?)?,
        max_targets: p.u64("max_targets")? as usize,
        max_output_poses: p.u64("max_output_poses")? as usize,
    };
    if limits.roll_samples == 0 || limits.roll_samples > MAX_ROLL_SAMPLES {
        return Err(format!("parameter roll_samples must be in 1..={MAX_ROLL_SAMPLES}").into());
    }
    let log = ros.log.clone();
    let in_name = ros.name("~/port_targets")?;
    let out_name = ros.name("~/tool_base_targets")?;
    let srv_name = ros.name("~/plan_tool_base")?;
    let sub = ros
        .node
        .ros_subscription::<PortTargets>(&in_name, &qos::reliable())?;
    let publisher = ros
        .node
        .ros_publisher::<ToolBaseTargets>(&out_name, &qos::latched(10))?;
    let server = ros
        .node
        .ros_server::<PlanToolBase>(&srv_name, &qos::services())?;
    let tools = RefCell::new(Tools::default());
    log.info(format!(
        "{} up (domain {}): {in_name} -> {out_name}, service {srv_name}; tools {}",
        ros.names.fully_qualified(),
        ros.domain_id,
        list_tools().join(", ")
    ));

    let topic_loop = async {
        loop {
            match sub.async_take().await {
                Ok((t, _)) => {
                    let out = match plan(&mut tools.borrow_mut(), &t, 0, &limits) {
                        Ok(o) => {
                            let valid = o.target_valid.iter().filter(|v| **v).count();
                            log.info(format!(
                                "port {}: {valid} of {} targets valid, {} tool-base poses",
                                t.port,
                                o.target_valid.len(),
                                o.tool_base_poses.poses.len()
                            ));
                            o
                        }
                        Err(why) => {
                            log.warn(format!("port_targets of port {} refused: {why}", t.port));
                            refused(&t, &why)
                        }
                    };
                    if let Err(e) = publisher.publish(out) {
                        log.warn(format!("tool_base_targets publish failed: {e:?}"));
                    }
                }
                Err(e) => log.warn(format!("port_targets: bad message: {e:?}")),
            }
        }
    };
    let service_loop = async {
        loop {
            match server.async_receive_request().await {
                Ok((id, req)) => {
                    let resp = match plan(
                        &mut tools.borrow_mut(),
                        &req.targets,
                        req.roll_samples,
                        &limits,
                    ) {
                        Ok(result) => PlanToolBaseResponse {
                            success: true,
                            message: String::new(),
                            result,
                        },
                        Err(message) => {
                            log.warn(format!("plan_tool_base refused: {message}"));
                            PlanToolBaseResponse {
                                success: false,
                                message,
                                ..Default::default()
                            }
                        }
                    };
                    if let Err(e) = server.async_send_response(id, resp).await {
                        log.warn(format!("plan_tool_base response failed: {e:?}"));
                    }
                }
                Err(e) => log.warn(format!("plan_tool_base: bad request: {e:?}")),
            }
        }
    };
    ros.shutdown.clone().block_on(async {
        futures::future::join(topic_loop, service_loop).await;
    });
    log.info("shutting down");
    drop((sub, publisher, server));
    ros.stop();
    Ok(())
}
