//! The request handling of `capmap_server` (its `main.rs` is the ROS side): the served maps and the
//! answer to a `QueryReachability` request, and the node's parameters.

use nalgebra::Isometry3;
use ros2_client::ParameterValue as V;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use trocar::capmap::BuildOptions;
use trocar::capmap::{CapabilityMap, MirroredMap};
use trocar::robot::{Robot, Side};
use trocar_msgs::{
    builtin_interfaces::Time,
    srv::{QueryReachabilityRequest, QueryReachabilityResponse},
};
use trocar_node::convert::iso_from_pose;
use trocar_node::map_params;
use trocar_node::params::{ParamSpec, Params};
use trocar_node::runtime::BoxError;

/// The node's parameters.
pub fn specs() -> Vec<ParamSpec> {
    let mut specs = vec![
        ParamSpec::new(
            "robots",
            V::StringArray(vec!["g1".into()]),
            "robots to serve (robots/<name>)",
        ),
        ParamSpec::new("markers.enabled", V::Boolean(true), "publish ~/markers"),
        ParamSpec::new(
            "markers.max_points",
            V::Integer(4500),
            "voxels per MarkerArray message (40 B each: 4500 = 180 kB)",
        ),
        ParamSpec::new(
            "markers.max_messages",
            V::Integer(48),
            "MarkerArray messages in all (latched history depth); maps are decimated to fit",
        ),
        ParamSpec::new("markers.alpha", V::Double(0.5), "marker opacity"),
        ParamSpec::new(
            "query.max_poses",
            V::Integer(20_000),
            "largest query (request 56 B/pose, response 9 B/pose: 20000 = 1.1 MB in, 180 kB out)",
        ),
    ];
    specs.extend(map_params::specs(0));
    specs
}

/// The node's configuration (from its parameters, [`specs`]).
pub struct Config {
    pub robots: Vec<String>,
    pub opts: BuildOptions,
    pub cache: PathBuf,
    pub markers: bool,
    pub max_points: usize,
    pub max_messages: usize,
    pub alpha: f32,
    pub max_poses: usize,
}

/// Read and check the parameters.
pub fn config(p: &Params) -> Result<Config, BoxError> {
    let (opts, cache) = map_params::read(p)?;
    let robots = p.strings("robots");
    if robots.is_empty() {
        return Err("parameter 'robots' is empty: name at least one robot".into());
    }
    let max_points = p.u64("markers.max_points")? as usize;
    let max_messages = p.u64("markers.max_messages")? as usize;
    if max_points == 0 || max_messages < 2 * robots.len() {
        return Err(format!(
            "markers.max_points must be > 0 and markers.max_messages >= 2 per robot ({})",
            2 * robots.len()
        )
        .into());
    }
    Ok(Config {
        robots,
        opts,
        cache,
        markers: p.bool("markers.enabled"),
        max_points,
        max_messages,
        alpha: p.f64("markers.alpha") as f32,
        max_poses: p.u64("query.max_poses")? as usize,
    })
}

/// One robot's map once loaded.
pub struct Served {
    pub robot: Arc<Robot>,
    pub map: Arc<CapabilityMap>,
    pub file_hash: String,
    pub loaded: Time,
    /// (ee_from_t0)⁻¹ of the default mount.
    pub t0_to_ee: Isometry3<f64>,
}

/// A served robot's map: loading (samples so far), ready, or failed (why).
pub enum State {
    Loading(Arc<AtomicU64>),
    Ready(Served),
    Failed(String),
}

fn refuse(message: String) -> QueryReachabilityResponse {
    QueryReachabilityResponse {
        success: false,
        message,
        ..Default::default()
    }
}

/// The answer to a `QueryReachability` request: per pose reachable, score and count, or a refusal
/// naming the field at fault (unknown robot, arm or frame, no poses, too many, a bad pose).
pub fn answer(
    states: &BTreeMap<String, State>,
    req: &QueryReachabilityRequest,
    max_poses: usize,
) -> QueryReachabilityResponse {
    let served: Vec<&str> = states.keys().map(String::as_str).collect();
    let s = match states.get(&req.robot) {
        None => {
            return refuse(format!(
                "unknown robot '{}': this server serves {} (parameter 'robots')",
                req.robot,
                served.join(", ")
            ))
        }
        Some(State::Loading(p)) => {
            return refuse(format!(
                "the capability map of '{}' is still loading ({} samples so far); retry shortly",
                req.robot,
                p.load(Ordering::Relaxed)
            ))
        }
        Some(State::Failed(e)) => {
            return refuse(format!(
                "the capability map of '{}' is unavailable: {e}",
                req.robot
            ))
        }
        Some(State::Ready(s)) => s,
    };
    let side = match req.arm.as_str() {
        "left" => Side::Left,
        "right" => Side::Right,
        other => return refuse(format!("unknown arm '{other}' (left or right)")),
    };
    let base = &s.robot.config.base_frame;
    let frame = &req.poses.header.frame_id;
    let prefixed = format!("{}/{base}", req.robot);
    if frame != base && *frame != prefixed {
        return refuse(format!(
            "unknown frame '{frame}': poses must be in the base frame of '{}' ('{base}' or '{prefixed}'); \
             transform them first",
            req.robot
        ));
    }
    let poses = &req.poses.poses;
    if poses.is_empty() {
        return refuse("poses is empty: nothing to look up".into());
    }
    if poses.len() > max_poses {
        return refuse(format!(
            "{} poses exceed the limit of {max_poses} per request (parameter query.max_poses; \
             requests use 56 B and responses 9 B per pose): split the request",
            poses.len()
        ));
    }
    let map = &s.map;
    let orientations = map.grid().orientations() as f32;
    let mut out = QueryReachabilityResponse {
        success: true,
        message: String::new(),
        reachable: Vec::with_capacity(poses.len()),
        score: Vec::with_capacity(poses.len()),
        count: Vec::with_capacity(poses.len()),
    };
    for (i, p) in poses.iter().enumerate() {
        let t0 = match iso_from_pose(p) {
            Ok(t) => t,
            Err(e) => return refuse(format!("poses[{i}]: {e}")),
        };
        let ee = t0 * s.t0_to_ee;
        let l = if side == map.arm() {
            map.lookup(&ee)
        } else {
            MirroredMap::new(map).lookup(&ee).stored
        };
        let score = l
            .bin
            .and_then(|b| map.compact_id(b.voxel))
            .map_or(0.0, |c| map.voxel_orientations(c) as f32 / orientations);
        out.reachable.push(l.reachable());
        out.score.push(score);
        out.count.push(l.count.into());
    }
    out
}
