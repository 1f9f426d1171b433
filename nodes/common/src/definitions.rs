//! Message definitions as rosbag2 stores them in a bag's schema (`ros2msg` encoding): the type's own
//! `.msg` text, then every type it uses (depth first, each once), each after a line of 80 `=` and a
//! `MSG: pkg/Type` line. The texts are compiled in from `msgs/trocar_msgs/` and from the verbatim
//! common_interfaces copies in `msgs/rust/definitions/` (which `tests/ros/setup_env.sh` checks against
//! the installed ROS packages). Action parts (`pkg/action/Name_Goal`, `_Result`, `_Feedback`) are the
//! three sections of the `.action` file.

macro_rules! defs {
    ($($ty:literal => $path:literal),* $(,)?) => {
        &[$(($ty, include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../msgs/", $path)))),*]
    };
}

/// `(type name, file text)` of every definition known here.
const FILES: &[(&str, &str)] = defs! {
    "builtin_interfaces/msg/Time" => "rust/definitions/builtin_interfaces/msg/Time.msg",
    "builtin_interfaces/msg/Duration" => "rust/definitions/builtin_interfaces/msg/Duration.msg",
    "std_msgs/msg/Header" => "rust/definitions/std_msgs/msg/Header.msg",
    "std_msgs/msg/ColorRGBA" => "rust/definitions/std_msgs/msg/ColorRGBA.msg",
    "geometry_msgs/msg/Point" => "rust/definitions/geometry_msgs/msg/Point.msg",
    "geometry_msgs/msg/Vector3" => "rust/definitions/geometry_msgs/msg/Vector3.msg",
    "geometry_msgs/msg/Quaternion" => "rust/definitions/geometry_msgs/msg/Quaternion.msg",
    "geometry_msgs/msg/Pose" => "rust/definitions/geometry_msgs/msg/Pose.msg",
    "geometry_msgs/msg/PoseArray" => "rust/definitions/geometry_msgs/msg/PoseArray.msg",
    "geometry_msgs/msg/PoseStamped" => "rust/definitions/geometry_msgs/msg/PoseStamped.msg",
    "geometry_msgs/msg/Transform" => "rust/definitions/geometry_msgs/msg/Transform.msg",
    "geometry_msgs/msg/TransformStamped" => "rust/definitions/geometry_msgs/msg/TransformStamped.msg",
    "tf2_msgs/msg/TFMessage" => "rust/definitions/tf2_msgs/msg/TFMessage.msg",
    "trocar_msgs/msg/CapabilityMapList" => "trocar_msgs/msg/CapabilityMapList.msg",
    "trocar_msgs/msg/CapabilityMapMetadata" => "trocar_msgs/msg/CapabilityMapMetadata.msg",
    "trocar_msgs/msg/HumanoidPlacement" => "trocar_msgs/msg/HumanoidPlacement.msg",
    "trocar_msgs/msg/PortReach" => "trocar_msgs/msg/PortReach.msg",
    "trocar_msgs/msg/PortSpec" => "trocar_msgs/msg/PortSpec.msg",
    "trocar_msgs/msg/PortTargets" => "trocar_msgs/msg/PortTargets.msg",
    "trocar_msgs/msg/ToolBaseTargets" => "trocar_msgs/msg/ToolBaseTargets.msg",
    "trocar_msgs/action/PlanPlacement" => "trocar_msgs/action/PlanPlacement.action",
};

/// A type without a definition here.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no message definition for '{0}'")]
pub struct UnknownType(pub String);

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The `.msg` text of one type (no dependencies).
pub fn own_definition(type_name: &str) -> Result<&'static str, UnknownType> {
    if let Some((_, text)) = FILES.iter().find(|(t, _)| *t == type_name) {
        return Ok(text);
    }
    // pkg/action/Name_Goal | _Result | _Feedback: a section of pkg/action/Name.
    let unknown = || UnknownType(type_name.to_string());
    let (pkg, rest) = type_name.split_once("/action/").ok_or_else(unknown)?;
    let (action, part) = rest.rsplit_once('_').ok_or_else(unknown)?;
    let idx = match part {
        "Goal" => 0,
        "Result" => 1,
        "Feedback" => 2,
        _ => return Err(unknown()),
    };
    let file = own_definition(&format!("{pkg}/action/{action}"))?;
    split_sections(file).get(idx).copied().ok_or_else(unknown)
}

/// The sections of a `.srv` / `.action` text, split at lines that are exactly `---`.
fn split_sections(text: &'static str) -> Vec<&'static str> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut pos = 0;
    for line in text.split_inclusive('\n') {
        if line.trim_end() == "---" {
            out.push(&text[start..pos]);
            start = pos + line.len();
        }
        pos += line.len();
    }
    out.push(&text[start..]);
    out
}

/// Field types a definition uses that are messages, as `pkg/msg/Type`, in order of appearance.
fn dependencies(pkg: &str, text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        let Some(ty) = line.split_whitespace().next() else {
            continue;
        };
        let rest = line[ty.len()..].trim();
        // Constants: "int32 NAME=1" (a default value has whitespace before it, a constant does not).
        if rest
            .split_whitespace()
            .next()
            .is_some_and(|n| n.contains('='))
        {
            continue;
        }
        let base = ty.split('[').next().unwrap_or(ty);
        let base = base.split("<=").next().unwrap_or(base);
        if PRIMITIVES.contains(&base) {
            continue;
        }
        let full = match base.split('/').collect::<Vec<_>>()[..] {
            [p, t] => format!("{p}/msg/{t}"),
            [p, k, t] => format!("{p}/{k}/{t}"),
            ["Header"] => "std_msgs/msg/Header".to_string(),
            [t] => format!("{pkg}/msg/{t}"),
            _ => continue,
        };
        if !out.contains(&full) {
            out.push(full);
        }
    }
    out
}

/// `text` with relative message field types written as `pkg/Type` (same meaning; readers that resolve
/// relative names against the schema name, e.g. `pkg/action/...`, then find the sections).
fn qualify(pkg: &str, text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    for line in text.lines() {
        let code = line.split('#').next().unwrap_or("");
        let ty = code.split_whitespace().next().unwrap_or("");
        let base = ty.split('[').next().unwrap_or(ty);
        let base = base.split("<=").next().unwrap_or(base);
        let is_const = code.trim()[ty.len()..]
            .split_whitespace()
            .next()
            .is_some_and(|n| n.contains('='));
        if !ty.is_empty() && !base.contains('/') && !PRIMITIVES.contains(&base) && !is_const {
            let start = line.find(ty).unwrap_or(0);
            let full = if base == "Header" { "std_msgs" } else { pkg };
            out.push_str(&line[..start]);
            out.push_str(full);
            out.push('/');
            out.push_str(&line[start..]);
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    out
}

/// The full definition of `type_name` as stored in a rosbag2 schema.
pub fn full_definition(type_name: &str) -> Result<String, UnknownType> {
    let pkg = type_name.split('/').next().unwrap_or("");
    let mut text = qualify(pkg, own_definition(type_name)?)
        .trim_end()
        .to_string();
    text.push('\n');
    let mut seen: Vec<String> = vec![type_name.to_string()];
    let mut stack: Vec<String> = dependencies(pkg, own_definition(type_name)?);
    stack.reverse();
    while let Some(dep) = stack.pop() {
        if seen.contains(&dep) {
            continue;
        }
        let def = own_definition(&dep)?;
        seen.push(dep.clone());
        let short = dep.replacen("/msg/", "/", 1);
        text.push_str(&"=".repeat(80));
        text.push_str(&format!("\nMSG: {short}\n"));
        let dep_pkg = dep.split('/').next().unwrap_or("");
        text.push_str(qualify(dep_pkg, def).trim_end());
        text.push('\n');
        let mut more = dependencies(dep_pkg, def);
        more.reverse();
        stack.extend(more);
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_sections_and_closure() {
        let goal = own_definition("trocar_msgs/action/PlanPlacement_Goal").unwrap();
        assert!(goal.contains("string procedure") && !goal.contains("elapsed_s"));
        let fb = own_definition("trocar_msgs/action/PlanPlacement_Feedback").unwrap();
        assert!(fb.contains("best_score"));
        let full = full_definition("trocar_msgs/action/PlanPlacement_Result").unwrap();
        for dep in [
            "MSG: trocar_msgs/HumanoidPlacement",
            "MSG: trocar_msgs/PortReach",
            "MSG: geometry_msgs/PoseStamped",
            "MSG: geometry_msgs/TransformStamped",
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time",
            "MSG: geometry_msgs/Quaternion",
        ] {
            assert_eq!(full.matches(dep).count(), 1, "{dep} in\n{full}");
        }
        assert!(full.starts_with("# Result"));
        // Relative field types are written qualified.
        assert!(full.contains("trocar_msgs/HumanoidPlacement[] placements"));
        assert!(full.contains("trocar_msgs/PortReach[] ports"));
        assert!(full.contains("geometry_msgs/Point position"));
        assert!(matches!(full_definition("x/msg/Nope"), Err(UnknownType(_))));
    }

    #[test]
    fn every_file_resolves() {
        for (t, _) in FILES {
            if !t.contains("/action/") {
                full_definition(t).unwrap();
            }
        }
        let tf = full_definition("tf2_msgs/msg/TFMessage").unwrap();
        assert!(tf.contains("MSG: geometry_msgs/Vector3"));
    }
}
