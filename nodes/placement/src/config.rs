//! The placement node's parameters (printed by `--help`) and its configuration read from them.

use ros2_client::ParameterValue as V;
use std::path::PathBuf;
use std::time::Duration;
use trocar::capmap::BuildOptions;
use trocar::placement::method::{Method, PlanOptions};
use trocar_node::map_params;
use trocar_node::params::{ParamSpec, Params};
use trocar_node::runtime::BoxError;

pub fn specs() -> Vec<ParamSpec> {
    let mut specs = vec![
        ParamSpec::new(
            "method",
            V::String("every-port".into()),
            "method when a goal gives none: every-port, exact, base-mount, base, heuristic",
        ),
        ParamSpec::new(
            "eval.samples",
            V::Integer(1000),
            "IK-verified tip targets per port when a goal's n_targets is 0",
        ),
        ParamSpec::new(
            "max_targets",
            V::Integer(20_000),
            "largest n_targets (or explicit tip targets) per port a goal may ask for",
        ),
        ParamSpec::new(
            "plan.options_file",
            V::String(String::new()),
            "placement options YAML (trocar::placement::method::PlanOptions); empty: defaults",
        ),
        ParamSpec::new(
            "record",
            V::Boolean(true),
            "record every run as a rosbag2 bag",
        ),
        ParamSpec::new(
            "bag_dir",
            V::String("trocar_bags".into()),
            "directory of the run bags (relative: to the working directory)",
        ),
        ParamSpec::new(
            "result_timeout_s",
            V::Double(900.0),
            "how long finished goals' results are kept for clients",
        ),
        ParamSpec::new(
            "feedback_wait_s",
            V::Double(1.0),
            "wait up to this for the client's feedback subscription before starting",
        ),
    ];
    specs.extend(map_params::specs(1 << 28));
    specs
}

pub struct Config {
    pub method: Method,
    pub eval_samples: usize,
    pub max_targets: usize,
    pub plan: PlanOptions,
    pub build: BuildOptions,
    pub cache: PathBuf,
    pub record: bool,
    pub bag_dir: PathBuf,
    pub feedback_wait: Duration,
}

/// The configuration from the node's parameters, and how long results are kept.
pub fn config(p: &Params) -> Result<(Config, Duration), BoxError> {
    let method: Method = p.string("method").parse()?;
    let plan = match p.string("plan.options_file") {
        f if f.is_empty() => PlanOptions::default(),
        f => PlanOptions::from_yaml(
            &trocar_node::params::read_params_file(std::path::Path::new(&f))
                .map_err(|e| format!("plan.options_file {f}: {e}"))?,
        )
        .map_err(|e| format!("plan.options_file {f}: {e}"))?,
    };
    let (build, cache) = map_params::read(p)?;
    let timeout = p.f64("result_timeout_s");
    let wait = p.f64("feedback_wait_s");
    if !(timeout.is_finite() && timeout > 0.0 && wait.is_finite() && wait >= 0.0) {
        return Err("result_timeout_s must be > 0 and feedback_wait_s >= 0".into());
    }
    let eval_samples = p.u64("eval.samples")? as usize;
    if eval_samples == 0 {
        return Err("eval.samples must be > 0".into());
    }
    Ok((
        Config {
            method,
            eval_samples,
            max_targets: p.u64("max_targets")? as usize,
            plan,
            build,
            cache,
            record: p.bool("record"),
            bag_dir: PathBuf::from(p.string("bag_dir")),
            feedback_wait: Duration::from_secs_f64(wait),
        },
        Duration::from_secs_f64(timeout),
    ))
}
