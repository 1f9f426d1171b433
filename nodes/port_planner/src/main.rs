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

use std::cell::RefCell;
use trocar::task::tool::list_tools;
use trocar_msgs::{
    msg::{PortTargets, ToolBaseTargets},
    qos,
    srv::{PlanToolBase, PlanToolBaseResponse},
    NodeExt,
};
use trocar_node::runtime::BoxError;
use trocar_node::RosNode;
use trocar_port_planner::{limits, plan, refused, specs, Tools};

const NODE: &str = "port_planner";

fn main() {
    trocar_node::runtime::main_with(NODE, run);
}

fn run() -> Result<(), BoxError> {
    let mut ros = RosNode::start(NODE, &specs())?;
    let limits = limits(&ros.params)?;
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
