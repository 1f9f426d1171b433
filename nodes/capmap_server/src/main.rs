//! `capmap_server`: the capability maps of the configured robots on the ROS 2 graph.
//!
//! - loads each robot's left-arm map from the trocar cache, or builds and caches it (on a worker thread:
//!   the node answers from the start and says which maps are still loading); the right arm is served
//!   through the mirror S = diag(1, −1, 1);
//! - publishes `~/metadata` (`trocar_msgs/CapabilityMapList`, reliable, transient-local) and `~/markers`
//!   (`visualization_msgs/MarkerArray`: reachable voxels as CUBE_LISTs coloured by the log of their
//!   configuration count, one marker of at most `markers.max_points` voxels per message, decimated to
//!   fit `markers.max_messages` messages; transient-local);
//! - serves `~/query_reachability` (`trocar_msgs/QueryReachability`): tool-base poses t0 in the robot's
//!   base frame (`pelvis` or `<robot>/pelvis`) → per pose reachable, score (reachable orientation bins of
//!   the pose's voxel / all orientation bins) and count (configurations of the pose's bin). The E pose
//!   looked up is `base_from_t0 · (ee_from_t0)⁻¹` with the robot's default mount (`tool_mount` of its
//!   robot.yaml, no rotation). Requests above `query.max_poses` poses are refused with the limit named.

use nalgebra::{Isometry3, Translation3, Vector3};
use sha2::{Digest, Sha256};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use trocar::capmap::cache::{load_or_build, CacheOutcome};
use trocar::capmap::BuildEvent;
use trocar::robot::{resolve_robot, Robot, Side};
use trocar_capmap_server::{answer, config, specs, Config, Served, State};
use trocar_msgs::{
    builtin_interfaces::Time,
    geometry_msgs::{Point, Pose, Quaternion, Transform, TransformStamped, Vector3 as MVector3},
    msg::{CapabilityMapList, CapabilityMapMetadata},
    qos,
    srv::QueryReachability,
    std_msgs::{ColorRGBA, Header},
    tf2_msgs::TFMessage,
    visualization_msgs::{Marker, MarkerArray},
    NodeExt,
};
use trocar_node::runtime::BoxError;
use trocar_node::{Logger, RosNode};

const NODE: &str = "capmap_server";

enum LoaderMsg {
    Ready(String, Served),
    Failed(String, String),
}

/// Load or build one robot's left map (worker thread).
fn load(name: &str, cfg: &Config, progress: &AtomicU64, log: &Logger) -> Result<Served, String> {
    let robot = Robot::load(&resolve_robot(name).map_err(|e| e.to_string())?)
        .map_err(|e| format!("robot '{name}': {e}"))?;
    log.info(format!(
        "robot '{name}': loading the left-arm map ({}) from {}",
        cfg.opts.grid.key(),
        cfg.cache.display()
    ));
    let on_event = |e: BuildEvent| match e {
        BuildEvent::Progress { samples } => progress.store(samples, Ordering::Relaxed),
        BuildEvent::Checkpoint { point, growth } => log.info(format!(
            "robot '{name}': {} samples, {} reachable bins{}",
            point.samples,
            point.reachable_bins,
            growth.map_or(String::new(), |g| format!(" (+{:.2} %)", 100.0 * g))
        )),
        _ => {}
    };
    let (map, outcome) = load_or_build(&cfg.cache, &robot, Side::Left, &cfg.opts, &on_event)
        .map_err(|e| format!("robot '{name}': {e}"))?;
    let path = match outcome {
        CacheOutcome::Loaded(p) => {
            log.info(format!("robot '{name}': loaded {}", p.display()));
            p
        }
        CacheOutcome::Built { path, refused } => {
            if let Some(e) = refused {
                log.warn(format!(
                    "robot '{name}': refused the cached map ({e}); rebuilt it"
                ));
            }
            log.info(format!(
                "robot '{name}': built and cached {}",
                path.display()
            ));
            path
        }
    };
    let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let file_hash = format!("{:x}", Sha256::digest(&bytes));
    let mount = Vector3::from(robot.config.tool_mount.translation);
    Ok(Served {
        t0_to_ee: Isometry3::from_parts(Translation3::from(-mount), Default::default()),
        robot: Arc::new(robot),
        map: Arc::new(map),
        file_hash,
        loaded: Time::now(),
    })
}

/// The frame of a served robot's maps and markers, `<robot>/<base frame>`: the robot model's base,
/// put on `/tf_static` at the world origin (a model, not a placed humanoid `<robot>_<i>`).
fn map_frame(s: &Served) -> String {
    format!("{}/{}", s.robot.name(), s.robot.config.base_frame)
}

/// `world → <robot>/<base frame>` (identity) for every served robot.
fn map_frames(states: &BTreeMap<String, State>) -> TFMessage {
    let transforms = states
        .values()
        .filter_map(|st| match st {
            State::Ready(s) => Some(TransformStamped {
                header: Header::new(s.loaded, "world"),
                child_frame_id: map_frame(s),
                transform: Transform {
                    translation: MVector3::new(0.0, 0.0, 0.0),
                    rotation: Quaternion::IDENTITY,
                },
            }),
            _ => None,
        })
        .collect();
    TFMessage { transforms }
}

fn metadata(s: &Served, side: Side) -> CapabilityMapMetadata {
    let m = s.map.meta();
    let mirrored = side != s.map.arm();
    let v = m.grid.voxel;
    let mut lo = m.bbox.lo;
    if mirrored {
        // Voxel (i, j, l) ↔ (i, −j−1, l).
        lo[1] = -(m.bbox.lo[1] + m.bbox.dims[1] as i32);
    }
    CapabilityMapMetadata {
        header: Header::new(s.loaded, map_frame(s)),
        robot: m.robot.clone(),
        arm: side.name().into(),
        model_hash: m.model_hash.clone(),
        file_hash: s.file_hash.clone(),
        voxel_size: v,
        n_directions: m.grid.directions,
        n_rolls: m.grid.rolls,
        origin: Point::new(lo[0] as f64 * v, lo[1] as f64 * v, lo[2] as f64 * v),
        dims: m.bbox.dims,
        reachable_bins: m.reachable_bins,
        reachable_voxels: m.reachable_voxels,
        samples: m.samples,
        convergence_samples: m.convergence.iter().map(|c| c.samples).collect(),
        convergence_reachable_bins: m.convergence.iter().map(|c| c.reachable_bins).collect(),
        mirrored,
    }
}

/// Colour ramp (blue → cyan → green → yellow → red) of t in [0, 1].
fn ramp(t: f64, alpha: f32) -> ColorRGBA {
    let t = t.clamp(0.0, 1.0) * 4.0;
    let (r, g, b) = match t as u32 {
        0 => (0.0, t, 1.0),
        1 => (0.0, 1.0, 2.0 - t),
        2 => (t - 2.0, 1.0, 0.0),
        _ => (1.0, (4.0 - t).max(0.0), 0.0),
    };
    ColorRGBA::new(r as f32, g as f32, b as f32, alpha)
}

/// The marker messages of one arm: at most `budget` messages of at most `max_points` voxels.
fn markers(s: &Served, side: Side, cfg: &Config, budget: usize) -> Vec<MarkerArray> {
    let map = &s.map;
    let g = map.grid();
    let n = map.reachable_voxel_count();
    let stride = n.div_ceil(budget * cfg.max_points).max(1);
    let max_count = (0..n)
        .map(|c| map.voxel_configurations(c))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let flip = if side != map.arm() { -1.0 } else { 1.0 };
    let (mut points, mut colors) = (Vec::new(), Vec::new());
    for c in (0..n).step_by(stride) {
        let p = g.voxel_center(map.compact_voxel(c));
        points.push(Point::new(p.x, flip * p.y, p.z));
        let k = map.voxel_configurations(c) as f64;
        colors.push(ramp((1.0 + k).ln() / (1.0 + max_count).ln(), cfg.alpha));
    }
    let size = g.params.voxel * stride as f64;
    let header = Header::new(s.loaded, map_frame(s));
    points
        .chunks(cfg.max_points)
        .zip(colors.chunks(cfg.max_points))
        .enumerate()
        .map(|(i, (pts, cols))| MarkerArray {
            markers: vec![Marker {
                header: header.clone(),
                ns: format!("{}/{}", s.robot.name(), side),
                id: i as i32,
                r#type: Marker::CUBE_LIST,
                action: Marker::ADD,
                pose: Pose::default(),
                scale: MVector3::new(size, size, size),
                color: ColorRGBA::new(1.0, 1.0, 1.0, cfg.alpha),
                points: pts.to_vec(),
                colors: cols.to_vec(),
                ..Default::default()
            }],
        })
        .collect()
}

fn main() {
    trocar_node::runtime::main_with(NODE, run);
}

fn run() -> Result<(), BoxError> {
    let mut ros = RosNode::start(NODE, &specs())?;
    let cfg = Arc::new(config(&ros.params)?);
    let log = ros.log.clone();
    let latched = qos::latched(1);
    let metadata_pub = ros
        .node
        .ros_publisher::<CapabilityMapList>(&ros.name("~/metadata")?, &latched)?;
    let markers_pub = ros
        .node
        .ros_publisher::<MarkerArray>(&ros.name("~/markers")?, &qos::latched(cfg.max_messages))?;
    let tf_pub = ros
        .node
        .ros_publisher::<TFMessage>(&ros.name("/tf_static")?, &latched)?;
    let server = ros
        .node
        .ros_server::<QueryReachability>(&ros.name("~/query_reachability")?, &qos::services())?;

    // Worker: one robot after the other (a build uses every core).
    let (tx, rx) = async_channel::unbounded::<LoaderMsg>();
    let states = RefCell::new(BTreeMap::new());
    let mut progress = Vec::new();
    for r in &cfg.robots {
        let p = Arc::new(AtomicU64::new(0));
        states
            .borrow_mut()
            .insert(r.clone(), State::Loading(p.clone()));
        progress.push((r.clone(), p));
    }
    {
        let (cfg, log, shutdown) = (cfg.clone(), log.clone(), ros.shutdown.clone());
        std::thread::Builder::new()
            .name("capmap-loader".into())
            .spawn(move || {
                for (name, p) in progress {
                    if shutdown.is_set() {
                        break;
                    }
                    let msg = match load(&name, &cfg, &p, &log) {
                        Ok(s) => LoaderMsg::Ready(name, s),
                        Err(e) => LoaderMsg::Failed(name, e),
                    };
                    if tx.send_blocking(msg).is_err() {
                        break;
                    }
                }
            })?;
    }
    log.info(format!(
        "{} up (domain {}): serving {} on {}; maps {} loading",
        ros.names.fully_qualified(),
        ros.domain_id,
        cfg.robots.join(", "),
        ros.names.resolve("~/query_reachability")?,
        cfg.opts.grid.key()
    ));

    let loader_loop = async {
        while let Ok(msg) = rx.recv().await {
            let mut st = states.borrow_mut();
            match msg {
                LoaderMsg::Ready(name, s) => {
                    log.info(format!(
                        "robot '{name}': {} reachable bins in {} voxels; serving both arms",
                        s.map.reachable_bin_count(),
                        s.map.reachable_voxel_count()
                    ));
                    if cfg.markers {
                        let budget = cfg.max_messages / (2 * cfg.robots.len());
                        for side in Side::BOTH {
                            for m in markers(&s, side, &cfg, budget) {
                                if let Err(e) = markers_pub.publish(m) {
                                    log.warn(format!("markers publish failed: {e:?}"));
                                }
                            }
                        }
                    }
                    st.insert(name, State::Ready(s));
                }
                LoaderMsg::Failed(name, e) => {
                    log.error(format!("robot '{name}': {e}"));
                    st.insert(name, State::Failed(e));
                }
            }
            let list = CapabilityMapList {
                maps: st
                    .values()
                    .filter_map(|s| match s {
                        State::Ready(s) => Some(Side::BOTH.map(|side| metadata(s, side))),
                        _ => None,
                    })
                    .flatten()
                    .collect(),
            };
            if let Err(e) = metadata_pub.publish(list) {
                log.warn(format!("metadata publish failed: {e:?}"));
            }
            if let Err(e) = tf_pub.publish(map_frames(&st)) {
                log.warn(format!("/tf_static publish failed: {e:?}"));
            }
        }
        futures::future::pending::<()>().await;
    };

    let service_loop = async {
        loop {
            match server.async_receive_request().await {
                Ok((id, req)) => {
                    let t = std::time::Instant::now();
                    let resp = answer(&states.borrow(), &req, cfg.max_poses);
                    if !resp.success {
                        log.warn(format!("query_reachability refused: {}", resp.message));
                    } else {
                        log.debug(format!(
                            "query_reachability: {} poses of {}/{} in {:.2} ms",
                            req.poses.poses.len(),
                            req.robot,
                            req.arm,
                            t.elapsed().as_secs_f64() * 1e3
                        ));
                    }
                    if let Err(e) = server.async_send_response(id, resp).await {
                        log.warn(format!("query_reachability response failed: {e:?}"));
                    }
                }
                Err(e) => log.warn(format!("query_reachability: bad request: {e:?}")),
            }
        }
    };

    ros.shutdown.clone().block_on(async {
        futures::future::join(loader_loop, service_loop).await;
    });
    log.info("shutting down");
    drop(server);
    ros.stop();
    Ok(())
}
