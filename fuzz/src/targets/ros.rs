//! The ROS command line of the nodes: arguments and a params file, resolved as `RosNode::start`
//! does, then read by each node's configuration.

use crate::targets::Outcome;
use trocar_node::args::RosArgs;
use trocar_node::names::Names;
use trocar_node::params::{ParamSpec, Params};

/// A node's configuration reader.
type ReadConfig = fn(&Params) -> Result<(), String>;

/// Separates the arguments (one per line) from the params file text in an input.
pub const SEPARATOR: &str = "\n#--- params file ---\n";

fn params_path() -> std::path::PathBuf {
    std::env::temp_dir().join(format!("trocar-fuzz-params-{}.yaml", std::process::id()))
}

/// Arguments one per line, [`SEPARATOR`], a params YAML file (given to every node as a
/// `--params-file`).
pub fn ros_args(data: &[u8]) -> Outcome {
    let text = std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))?;
    let (argv, file) = match text.split_once(SEPARATOR) {
        Some((a, f)) => (a, Some(f)),
        None => (text, None),
    };
    let mut args: Vec<String> = argv.lines().map(str::to_string).collect();
    if let Some(f) = file {
        let path = params_path();
        std::fs::write(&path, f).map_err(|e| format!("{}: {e}", path.display()))?;
        args.extend([
            "--ros-args".into(),
            "--params-file".into(),
            path.display().to_string(),
        ]);
    }
    let args = RosArgs::parse(args).map_err(|e| e.to_string())?;
    let mut errors = Vec::new();
    let nodes: [(&str, Vec<ParamSpec>, ReadConfig); 3] = [
        ("capmap_server", trocar_capmap_server::specs(), |p| {
            trocar_capmap_server::config(p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
        ("port_planner", trocar_port_planner::specs(), |p| {
            trocar_port_planner::limits(p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
        ("placement", trocar_placement_node::config::specs(), |p| {
            trocar_placement_node::config::config(p)
                .map(|_| ())
                .map_err(|e| e.to_string())
        }),
    ];
    for (node, specs, read) in &nodes {
        if let Err(e) = start(&args, node, specs, *read) {
            errors.push(format!("{node}: {e}"));
        }
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors.join("; "))
    }
}

/// What `RosNode::start` does before DDS: names, parameters; then the node's own reading.
fn start(args: &RosArgs, node: &str, specs: &[ParamSpec], read: ReadConfig) -> Result<(), String> {
    let name = args.resolved_node_name(node);
    let namespace = args.resolved_namespace(&name, "/");
    let names = Names::new(&namespace, &name, &args.remaps).map_err(|e| e.to_string())?;
    ros2_client::NodeName::new(&namespace, &name).map_err(|e| format!("{e:?}"))?;
    for topic in [
        "~/query_reachability",
        "~/plan_placement",
        "/tf_static",
        "markers",
    ] {
        names.resolve(topic).map_err(|e| e.to_string())?;
    }
    let (params, _warnings) =
        Params::load(specs, args, &names.fully_qualified(), &name).map_err(|e| e.to_string())?;
    read(&params)
}
