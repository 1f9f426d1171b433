//! Test-only ROS 2 peer for `tests/ros/test_msgs_interop.py`: checks that trocar-msgs' types are
//! wire-compatible with rclpy. Not a trocar node.
//!
//! * publishes once, latched (reliable, transient-local, depth 1):
//!   `/trocar_interop/capability_maps` (CapabilityMapList), `/trocar_interop/markers` (MarkerArray),
//!   `/trocar_interop/tf_static` (TFMessage);
//! * serves `/trocar_interop/query_reachability` (QueryReachability) with a dummy answer computed
//!   from the request: `reachable[i] = x_i > 0`, `score[i] = clamp(z_i, 0, 1)`,
//!   `count[i] = 10 i + len(robot)`, `success = robot != ""`,
//!   `message = "<robot>:<arm>:<frame_id>:<n>"`;
//! * serves the action `/trocar_interop/plan_placement` (PlanPlacement): two feedbacks, then a
//!   result derived from the goal (see `plan_result`);
//! * logs one line "msgs_interop_peer ready" to `/rosout`.
//!
//! Every message sent and every request / goal received is printed on stdout as one JSON line, so
//! the test can compare what rclpy decoded with what was sent. Stops when stdin closes, on a
//! `stop` line on stdin, or after `--timeout-s` seconds (default 120).
//! The domain id comes from `ROS_DOMAIN_ID` (ros2-client ignores it otherwise).

use std::f64::consts::FRAC_1_SQRT_2;
use std::io::{BufRead, Write};
use std::time::Duration;

use futures::{channel::mpsc, FutureExt, StreamExt};
use ros2_client::{
    action::{ActionServerQosPolicies, AsyncActionServer, GoalEndStatus},
    rosout, Context, ContextOptions, Name, NodeName, NodeOptions,
};
use serde::Serialize;
use trocar_msgs::{
    action::{PlanPlacement, PlanPlacementFeedback, PlanPlacementGoal, PlanPlacementResult},
    builtin_interfaces::{Duration as RosDuration, Time},
    geometry_msgs::{Point, Pose, PoseStamped, Quaternion, Transform, TransformStamped, Vector3},
    msg::{CapabilityMapList, CapabilityMapMetadata, HumanoidPlacement, PortReach},
    qos,
    sensor_msgs::CompressedImage,
    srv::{QueryReachability, QueryReachabilityRequest, QueryReachabilityResponse},
    std_msgs::{ColorRGBA, Header},
    tf2_msgs::TFMessage,
    visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate},
    NodeExt, RosMessage,
};

type BoxError = Box<dyn std::error::Error + Send + Sync>;

fn emit(event: &str, fields: serde_json::Value) {
    let mut obj = serde_json::json!({ "event": event });
    if let (Some(o), serde_json::Value::Object(extra)) = (obj.as_object_mut(), fields) {
        o.extend(extra);
    }
    let mut out = std::io::stdout().lock();
    writeln!(out, "{obj}").expect("stdout");
    out.flush().expect("stdout");
}

fn emit_msg<M: RosMessage + Serialize>(event: &str, topic: &str, msg: &M) {
    emit(
        event,
        serde_json::json!({ "topic": topic, "type": M::TYPE_NAME, "msg": msg }),
    );
}

fn capability_maps() -> CapabilityMapList {
    let map = |arm: &str, mirrored: bool| CapabilityMapMetadata {
        header: Header::new(Time::new(1_700_000_000, 5), "pelvis"),
        robot: "interop_bot".into(),
        arm: arm.into(),
        model_hash: "0123456789abcdef".into(),
        file_hash: format!("feedface-{arm}"),
        voxel_size: 0.05,
        n_directions: 50,
        n_rolls: 8,
        origin: Point::new(-0.5, if mirrored { -0.9 } else { 0.1 }, -0.25),
        dims: [20, 16, 24],
        reachable_bins: 123_456_789_012,
        reachable_voxels: 4321,
        samples: u64::MAX - 1,
        convergence_samples: vec![1000, 2000, 4000],
        convergence_reachable_bins: vec![10, 19, 27],
        mirrored,
    };
    CapabilityMapList {
        maps: vec![map("left", false), map("right", true)],
    }
}

fn markers() -> MarkerArray {
    let header = Header::new(Time::new(42, 999_999_999), "world");
    MarkerArray {
        markers: vec![
            Marker {
                header: header.clone(),
                ns: "reach".into(),
                id: -3,
                r#type: Marker::SPHERE_LIST,
                action: Marker::ADD,
                pose: Pose {
                    position: Point::new(1.5, -2.25, 0.125),
                    orientation: Quaternion::new(0.0, 0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2),
                },
                scale: Vector3::new(0.05, 0.05, 0.05),
                color: ColorRGBA::new(0.1, 0.2, 0.3, 0.4),
                lifetime: RosDuration::new(2, 500_000_000),
                frame_locked: true,
                points: vec![Point::new(0.0, 0.0, 0.0), Point::new(0.1, 0.2, 0.3)],
                colors: vec![
                    ColorRGBA::new(1.0, 0.0, 0.0, 1.0),
                    ColorRGBA::new(0.0, 1.0, 0.0, 0.5),
                ],
                texture_resource: "embedded://tex".into(),
                texture: CompressedImage {
                    header: header.clone(),
                    format: "png".into(),
                    data: vec![0x89, b'P', b'N', b'G', 0, 255],
                },
                uv_coordinates: vec![
                    UVCoordinate { u: 0.25, v: 0.75 },
                    UVCoordinate { u: 1.0, v: 0.0 },
                ],
                text: "Grüße, RViz".into(),
                mesh_resource: "embedded://mesh.stl".into(),
                mesh_file: MeshFile {
                    filename: "mesh.stl".into(),
                    data: vec![1, 2, 3, 4, 5],
                },
                mesh_use_embedded_materials: true,
            },
            Marker {
                header,
                ns: "labels".into(),
                id: 7,
                r#type: Marker::TEXT_VIEW_FACING,
                action: Marker::DELETEALL,
                text: "port 1".into(),
                ..Default::default()
            },
        ],
    }
}

fn tf_static() -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header::new(Time::new(7, 8), "world"),
            child_frame_id: "interop_bot/pelvis".into(),
            transform: Transform {
                translation: Vector3::new(0.4, -0.6, 0.9),
                rotation: Quaternion::new(0.0, 0.0, 1.0, 0.0),
            },
        }],
    }
}

fn answer(req: &QueryReachabilityRequest) -> QueryReachabilityResponse {
    let poses = &req.poses.poses;
    QueryReachabilityResponse {
        success: !req.robot.is_empty(),
        message: format!(
            "{}:{}:{}:{}",
            req.robot,
            req.arm,
            req.poses.header.frame_id,
            poses.len()
        ),
        reachable: poses.iter().map(|p| p.position.x > 0.0).collect(),
        score: poses
            .iter()
            .map(|p| p.position.z.clamp(0.0, 1.0) as f32)
            .collect(),
        count: (0..poses.len())
            .map(|i| 10 * i as u32 + req.robot.len() as u32)
            .collect(),
    }
}

/// One placement per robot; its ports are all goal ports, reach fractions are dummies.
fn plan_result(goal: &PlanPlacementGoal) -> PlanPlacementResult {
    let placements = goal
        .robots
        .iter()
        .enumerate()
        .map(|(i, robot)| HumanoidPlacement {
            name: format!("{robot}_{i}"),
            robot: robot.clone(),
            base: PoseStamped {
                header: Header::new(Time::new(1, 2), "world"),
                pose: Pose {
                    position: Point::new(i as f64, -0.5, 0.0),
                    orientation: Quaternion::IDENTITY,
                },
            },
            left_mount: TransformStamped {
                header: Header::new(Time::default(), format!("{robot}/left_ee")),
                child_frame_id: format!("{robot}/left_tool_base"),
                transform: Transform {
                    translation: Vector3::new(0.0, 0.0, 0.1),
                    rotation: Quaternion::IDENTITY,
                },
            },
            right_mount: TransformStamped {
                header: Header::new(Time::default(), format!("{robot}/right_ee")),
                child_frame_id: format!("{robot}/right_tool_base"),
                transform: Transform {
                    translation: Vector3::new(0.0, 0.0, -0.1),
                    rotation: Quaternion::IDENTITY,
                },
            },
            table_height: 0.75,
            ports: goal
                .ports
                .iter()
                .map(|p| PortReach {
                    port: p.id,
                    arm: p.arm.clone(),
                    n_targets: if p.tip_targets.poses.is_empty() {
                        goal.n_targets
                    } else {
                        p.tip_targets.poses.len() as u32
                    },
                    predicted_reach: 0.5,
                    verified_reach: 0.25,
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        })
        .collect();
    PlanPlacementResult {
        code: PlanPlacementResult::SUCCESS,
        success: true,
        message: format!("{} via {} seed {}", goal.procedure, goal.method, goal.seed),
        placements,
        elapsed_s: 0.125,
        warm_start: false,
        ..Default::default()
    }
}

fn feedbacks() -> [PlanPlacementFeedback; 2] {
    [
        PlanPlacementFeedback {
            phase: "sampling".into(),
            progress: 0.5,
            best_score: 0.75,
        },
        PlanPlacementFeedback {
            phase: "verifying".into(),
            progress: 1.0,
            best_score: 0.875,
        },
    ]
}

/// The action's feedback topic (ROS name) as rclpy's ActionClient subscribes to it.
const FEEDBACK_TOPIC: &str = "/trocar_interop/plan_placement/_action/feedback";

/// Resolves after `d` (a thread per timer: this peer needs only a few).
fn timer(d: Duration) -> futures::channel::oneshot::Receiver<()> {
    let (tx, rx) = futures::channel::oneshot::channel();
    std::thread::spawn(move || {
        std::thread::sleep(d);
        let _ = tx.send(());
    });
    rx
}

fn parse_timeout() -> Result<Duration, BoxError> {
    let mut args = std::env::args().skip(1);
    let mut timeout = Duration::from_secs(120);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--timeout-s" => {
                let v: f64 = args.next().ok_or("--timeout-s needs a value")?.parse()?;
                timeout = Duration::from_secs_f64(v);
            }
            other => return Err(format!("unknown argument {other:?}").into()),
        }
    }
    Ok(timeout)
}

fn main() -> Result<(), BoxError> {
    let timeout = parse_timeout()?;
    let domain_id: u16 = match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s.trim().parse()?,
        _ => 0,
    };

    // Stop on stdin EOF / "stop", or at the deadline.
    let (stop_tx, mut stop_rx) = mpsc::unbounded::<&'static str>();
    {
        let tx = stop_tx.clone();
        std::thread::spawn(move || {
            for line in std::io::stdin().lock().lines() {
                match line {
                    Ok(l) if l.trim() == "stop" => break,
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
            let _ = tx.unbounded_send("stdin");
        });
        let tx = stop_tx;
        std::thread::spawn(move || {
            std::thread::sleep(timeout);
            let _ = tx.unbounded_send("timeout");
        });
    }

    let context = Context::with_options(ContextOptions::new().domain_id(domain_id))?;
    let mut node = context.new_node(
        NodeName::new("/trocar_interop", "msgs_interop_peer")?,
        NodeOptions::new().enable_rosout(true),
    )?;
    let spinner = node.spinner()?;
    std::thread::spawn(move || futures::executor::block_on(spinner.spin()));

    let latched = qos::latched(1);
    let maps_topic = "/trocar_interop/capability_maps";
    let markers_topic = "/trocar_interop/markers";
    let tf_topic = "/trocar_interop/tf_static";
    let maps_pub = node.ros_publisher::<CapabilityMapList>(
        &Name::new("/trocar_interop", "capability_maps")?,
        &latched,
    )?;
    let markers_pub =
        node.ros_publisher::<MarkerArray>(&Name::new("/trocar_interop", "markers")?, &latched)?;
    let tf_pub =
        node.ros_publisher::<TFMessage>(&Name::new("/trocar_interop", "tf_static")?, &latched)?;
    let server = node.ros_server::<QueryReachability>(
        &Name::new("/trocar_interop", "query_reachability")?,
        &qos::services(),
    )?;
    let action_qos = ActionServerQosPolicies {
        goal_service: qos::services(),
        result_service: qos::services(),
        cancel_service: qos::services(),
        feedback_publisher: qos::reliable(),
        status_publisher: qos::latched(1),
    };
    let action_server = AsyncActionServer::new(node.ros_action_server::<PlanPlacement>(
        &Name::new("/trocar_interop", "plan_placement")?,
        action_qos,
    )?);

    let (maps, marks, tf) = (capability_maps(), markers(), tf_static());
    maps_pub
        .publish(maps.clone())
        .map_err(|e| format!("publish: {e:?}"))?;
    emit_msg("published", maps_topic, &maps);
    markers_pub
        .publish(marks.clone())
        .map_err(|e| format!("publish: {e:?}"))?;
    emit_msg("published", markers_topic, &marks);
    tf_pub
        .publish(tf.clone())
        .map_err(|e| format!("publish: {e:?}"))?;
    emit_msg("published", tf_topic, &tf);
    rosout!(
        node,
        ros2_client::ros2::LogLevel::Info,
        "msgs_interop_peer ready"
    );
    emit(
        "ready",
        serde_json::json!({ "domain_id": domain_id, "node": "/trocar_interop/msgs_interop_peer" }),
    );

    let service_loop = async {
        loop {
            match server.async_receive_request().await {
                Ok((id, req)) => {
                    let resp = answer(&req);
                    emit(
                        "request",
                        serde_json::json!({ "service": "/trocar_interop/query_reachability",
                                            "request": req, "response": resp }),
                    );
                    if let Err(e) = server.async_send_response(id, resp).await {
                        emit(
                            "error",
                            serde_json::json!({ "what": format!("send_response: {e:?}") }),
                        );
                    }
                }
                Err(e) => emit(
                    "error",
                    serde_json::json!({ "what": format!("receive_request: {e:?}") }),
                ),
            }
        }
    };

    let action_loop = async {
        loop {
            let handle = match action_server.receive_new_goal().await {
                Ok(h) => h,
                Err(e) => {
                    emit(
                        "error",
                        serde_json::json!({ "what": format!("receive_new_goal: {e:?}") }),
                    );
                    continue;
                }
            };
            let Some(goal) = action_server.get_new_goal(handle.clone()) else {
                continue;
            };
            emit(
                "goal",
                serde_json::json!({ "action": "/trocar_interop/plan_placement", "goal": goal }),
            );
            let result = async {
                let dbg = |e: &dyn std::fmt::Debug| format!("{e:?}");
                let accepted = action_server
                    .accept_goal(handle)
                    .await
                    .map_err(|e| dbg(&e))?;
                let executing = action_server
                    .start_executing_goal(accepted)
                    .await
                    .map_err(|e| dbg(&e))?;
                // Feedback is volatile: wait (bounded) until the client's feedback reader is
                // discovered, or it may miss feedback published right after the goal arrives.
                let matched = futures::select! {
                    _ = node.wait_for_subscription(FEEDBACK_TOPIC).fuse() => true,
                    _ = timer(Duration::from_secs(5)).fuse() => false,
                };
                if !matched {
                    emit(
                        "warning",
                        serde_json::json!({ "what": "no feedback subscriber after 5 s" }),
                    );
                }
                for fb in feedbacks() {
                    action_server
                        .publish_feedback(executing.clone(), fb.clone())
                        .await
                        .map_err(|e| dbg(&e))?;
                    emit("feedback", serde_json::json!({ "feedback": fb }));
                }
                // rclpy's ActionClient drops feedback that arrives after its goal's result, and
                // feedback and result travel on different DDS topics: give feedback a head start.
                let _ = timer(Duration::from_millis(1000)).await;
                let result = plan_result(&goal);
                emit("result", serde_json::json!({ "result": result }));
                action_server
                    .send_result_response(executing, GoalEndStatus::Succeeded, result)
                    .await
                    .map_err(|e| dbg(&e))?;
                Ok::<(), String>(())
            };
            if let Err(e) = result.await {
                emit(
                    "error",
                    serde_json::json!({ "what": format!("action: {e}") }),
                );
            }
        }
    };

    let reason = futures::executor::block_on(async {
        futures::select! {
            r = stop_rx.next().fuse() => r.unwrap_or("channel"),
            _ = futures::future::join(service_loop, action_loop).fuse() => "loops ended",
        }
    });
    emit("stopped", serde_json::json!({ "reason": reason }));
    Ok(())
}
