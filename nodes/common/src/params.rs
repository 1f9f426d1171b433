//! Typed node parameters. Each node declares its parameters with defaults ([`ParamSpec`]); values come
//! from, in increasing precedence: the defaults, params YAML files (`--params-file`, the ROS 2 format
//! below), and `-p name:=value`. A value of the wrong type is an error naming its source; a parameter
//! that is not declared is reported as a warning and ignored.
//!
//! ```yaml
//! capmap_server:            # node name, "/ns/node", "ns/node", "/**" or "/**/node"
//!   ros__parameters:
//!     robots: [g1, h1]
//!     grid:                 # nested keys join with '.': grid.voxel
//!       voxel: 0.05
//! ```

use crate::args::RosArgs;
use ros2_client::ParameterValue;
use serde_yaml::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// One declared parameter.
#[derive(Debug, Clone)]
pub struct ParamSpec {
    pub name: &'static str,
    pub default: ParameterValue,
    pub description: &'static str,
}

impl ParamSpec {
    pub fn new(name: &'static str, default: ParameterValue, description: &'static str) -> Self {
        ParamSpec {
            name,
            default,
            description,
        }
    }
}

/// A parameter problem: bad file, bad value, wrong type.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter error: {0}")]
pub struct ParamError(pub String);

/// The node's parameter values after all sources.
#[derive(Debug, Clone)]
pub struct Params {
    values: BTreeMap<String, ParameterValue>,
    /// Where each value came from ("default", a file, "-p").
    sources: BTreeMap<String, String>,
}

fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "bool",
        ParameterValue::Integer(_) => "integer",
        ParameterValue::Double(_) => "double",
        ParameterValue::String(_) => "string",
        ParameterValue::ByteArray(_) => "byte array",
        ParameterValue::BooleanArray(_) => "bool array",
        ParameterValue::IntegerArray(_) => "integer array",
        ParameterValue::DoubleArray(_) => "double array",
        ParameterValue::StringArray(_) => "string array",
    }
}

/// A YAML value as the parameter type of `like`, or why not. Integers are accepted for doubles, and
/// scalars for strings (so `-p name:=42` works for a string parameter), as rcl does for strings given
/// on the command line.
fn coerce(v: &Value, like: &ParameterValue) -> Result<ParameterValue, String> {
    let scalar_text = |v: &Value| match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        _ => None,
    };
    let got = || match v {
        Value::Null => "null".to_string(),
        Value::Bool(b) => format!("bool {b}"),
        Value::Number(n) => format!("number {n}"),
        Value::String(s) => format!("string '{s}'"),
        Value::Sequence(_) => "a list".to_string(),
        Value::Mapping(_) => "a mapping".to_string(),
        Value::Tagged(_) => "a tagged value".to_string(),
    };
    let bad = || Err(format!("expected {}, got {}", type_name(like), got()));
    let seq = |v: &Value| match v {
        Value::Sequence(s) => Some(s.clone()),
        _ => None,
    };
    Ok(match like {
        ParameterValue::Boolean(_) => match v {
            Value::Bool(b) => ParameterValue::Boolean(*b),
            _ => return bad(),
        },
        ParameterValue::Integer(_) => match v.as_i64() {
            Some(i) => ParameterValue::Integer(i),
            None => return bad(),
        },
        ParameterValue::Double(_) => match v.as_f64() {
            Some(f) => ParameterValue::Double(f),
            None => return bad(),
        },
        ParameterValue::String(_) => match scalar_text(v) {
            Some(s) => ParameterValue::String(s),
            None => return bad(),
        },
        ParameterValue::StringArray(_) => {
            // A single scalar is accepted as a one-element list ("-p robots:=g1").
            let items = seq(v).unwrap_or_else(|| vec![v.clone()]);
            let mut out = Vec::new();
            for it in &items {
                match scalar_text(it) {
                    Some(s) => out.push(s),
                    None => return bad(),
                }
            }
            ParameterValue::StringArray(out)
        }
        ParameterValue::DoubleArray(_) => {
            let Some(items) = seq(v) else { return bad() };
            let mut out = Vec::new();
            for it in &items {
                match it.as_f64() {
                    Some(f) => out.push(f),
                    None => return bad(),
                }
            }
            ParameterValue::DoubleArray(out)
        }
        ParameterValue::IntegerArray(_) => {
            let Some(items) = seq(v) else { return bad() };
            let mut out = Vec::new();
            for it in &items {
                match it.as_i64() {
                    Some(i) => out.push(i),
                    None => return bad(),
                }
            }
            ParameterValue::IntegerArray(out)
        }
        ParameterValue::BooleanArray(_) => {
            let Some(items) = seq(v) else { return bad() };
            let mut out = Vec::new();
            for it in &items {
                match it {
                    Value::Bool(b) => out.push(*b),
                    _ => return bad(),
                }
            }
            ParameterValue::BooleanArray(out)
        }
        ParameterValue::ByteArray(_) | ParameterValue::NotSet => return bad(),
    })
}

/// Flatten `ros__parameters` mappings into dotted names.
fn flatten(prefix: &str, v: &Value, out: &mut Vec<(String, Value)>) {
    if let Value::Mapping(m) = v {
        for (k, val) in m {
            let key = match k {
                Value::String(s) => s.clone(),
                other => serde_yaml::to_string(other)
                    .unwrap_or_default()
                    .trim()
                    .to_string(),
            };
            let name = if prefix.is_empty() {
                key
            } else {
                format!("{prefix}.{key}")
            };
            flatten(&name, val, out);
        }
    } else {
        out.push((prefix.to_string(), v.clone()));
    }
}

/// Whether a params-file node key applies to the node `fqn` (`/ns/name`).
fn key_matches(key: &str, fqn: &str, name: &str) -> bool {
    let key = key.trim();
    key == "/**"
        || key == name
        || key == fqn
        || key
            .strip_prefix('/')
            .is_some_and(|k| k == fqn.trim_start_matches('/'))
        || key == fqn.trim_start_matches('/')
        || key
            .strip_prefix("/**/")
            .is_some_and(|k| k == name || fqn.ends_with(&format!("/{k}")))
}

/// Largest params file read (bytes).
pub const MAX_PARAMS_FILE_BYTES: u64 = 1 << 20;

/// A params file's text, at most [`MAX_PARAMS_FILE_BYTES`] (an endless file such as `/dev/zero` is
/// refused, not read to the end).
pub fn read_params_file(path: &Path) -> Result<String, ParamError> {
    let bytes = trocar::robot::limits::read_bounded(path, MAX_PARAMS_FILE_BYTES)
        .map_err(|e| ParamError(format!("cannot read params file: {e}")))?;
    String::from_utf8(bytes)
        .map_err(|e| ParamError(format!("params file {} is not UTF-8: {e}", path.display())))
}

/// The `(name, value)` pairs a params YAML text sets for node `fqn`.
pub fn file_values(
    text: &str,
    path: &Path,
    fqn: &str,
    name: &str,
) -> Result<Vec<(String, Value)>, ParamError> {
    let doc: Value = trocar::yaml::from_str(text)
        .map_err(|e| ParamError(format!("{}: invalid YAML: {e}", path.display())))?;
    let Value::Mapping(top) = doc else {
        return Err(ParamError(format!(
            "{}: expected a mapping of node names to 'ros__parameters'",
            path.display()
        )));
    };
    let mut out = Vec::new();
    for (k, v) in &top {
        let Some(key) = k.as_str() else { continue };
        if !key_matches(key, fqn, name) {
            continue;
        }
        let Some(params) = v.get("ros__parameters") else {
            return Err(ParamError(format!(
                "{}: '{key}' has no 'ros__parameters' mapping",
                path.display()
            )));
        };
        flatten("", params, &mut out);
    }
    Ok(out)
}

impl Params {
    /// Resolve every declared parameter for node `fqn` (`/ns/name`). Returns the values and warnings
    /// (unknown parameter names).
    pub fn load(
        specs: &[ParamSpec],
        args: &RosArgs,
        fqn: &str,
        name: &str,
    ) -> Result<(Params, Vec<String>), ParamError> {
        let mut values: BTreeMap<String, ParameterValue> = specs
            .iter()
            .map(|s| (s.name.to_string(), s.default.clone()))
            .collect();
        let mut sources: BTreeMap<String, String> = specs
            .iter()
            .map(|s| (s.name.to_string(), "default".to_string()))
            .collect();
        let mut warnings = Vec::new();
        let mut set = |pname: &str, v: &Value, source: &str, warnings: &mut Vec<String>| {
            let Some(spec) = specs.iter().find(|s| s.name == pname) else {
                warnings.push(format!(
                    "{source}: ignoring unknown parameter '{pname}' (declared: {})",
                    specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
                ));
                return Ok(());
            };
            let value = coerce(v, &spec.default)
                .map_err(|e| ParamError(format!("{source}: parameter '{pname}': {e}")))?;
            values.insert(pname.to_string(), value);
            sources.insert(pname.to_string(), source.to_string());
            Ok::<(), ParamError>(())
        };
        for path in &args.params_files {
            let text = read_params_file(path)?;
            for (pname, v) in file_values(&text, path, fqn, name)? {
                set(&pname, &v, &path.display().to_string(), &mut warnings)?;
            }
        }
        for (pname, text) in &args.params {
            let v: Value =
                trocar::yaml::from_str(text).unwrap_or_else(|_| Value::String(text.clone()));
            set(pname, &v, "-p", &mut warnings)?;
        }
        Ok((Params { values, sources }, warnings))
    }

    /// Every value (for declaring them on the node).
    pub fn values(&self) -> impl Iterator<Item = (&str, &ParameterValue)> {
        self.values.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// Where a parameter's value came from.
    pub fn source(&self, name: &str) -> &str {
        self.sources.get(name).map_or("undeclared", String::as_str)
    }

    fn get(&self, name: &str) -> &ParameterValue {
        self.values
            .get(name)
            .unwrap_or_else(|| panic!("parameter '{name}' is not declared (programming error)"))
    }

    pub fn f64(&self, name: &str) -> f64 {
        match self.get(name) {
            ParameterValue::Double(v) => *v,
            ParameterValue::Integer(v) => *v as f64,
            other => panic!("parameter '{name}' is {other:?}, not a double"),
        }
    }

    pub fn i64(&self, name: &str) -> i64 {
        match self.get(name) {
            ParameterValue::Integer(v) => *v,
            other => panic!("parameter '{name}' is {other:?}, not an integer"),
        }
    }

    /// A non-negative integer, else an error naming the parameter.
    pub fn u64(&self, name: &str) -> Result<u64, ParamError> {
        let v = self.i64(name);
        u64::try_from(v).map_err(|_| {
            ParamError(format!(
                "parameter '{name}' must be >= 0, got {v} (from {})",
                self.source(name)
            ))
        })
    }

    pub fn bool(&self, name: &str) -> bool {
        match self.get(name) {
            ParameterValue::Boolean(v) => *v,
            other => panic!("parameter '{name}' is {other:?}, not a bool"),
        }
    }

    pub fn string(&self, name: &str) -> String {
        match self.get(name) {
            ParameterValue::String(v) => v.clone(),
            other => panic!("parameter '{name}' is {other:?}, not a string"),
        }
    }

    pub fn strings(&self, name: &str) -> Vec<String> {
        match self.get(name) {
            ParameterValue::StringArray(v) => v.clone(),
            other => panic!("parameter '{name}' is {other:?}, not a string array"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::new("robots", ParameterValue::StringArray(vec!["g1".into()]), ""),
            ParamSpec::new("grid.voxel", ParameterValue::Double(0.02), ""),
            ParamSpec::new("samples", ParameterValue::Integer(0), ""),
            ParamSpec::new("markers", ParameterValue::Boolean(true), ""),
            ParamSpec::new("frame", ParameterValue::String("pelvis".into()), ""),
        ]
    }

    #[test]
    fn precedence_default_file_command_line() {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        writeln!(
            f,
            "/**:\n  ros__parameters:\n    samples: 5\nother_node:\n  ros__parameters:\n    samples: 99\n\
             /ns/capmap_server:\n  ros__parameters:\n    robots: [h1, h1_2]\n    grid:\n      voxel: 1\n    bogus: 3"
        )
        .unwrap();
        let args = RosArgs::parse([
            "--ros-args".to_string(),
            "--params-file".to_string(),
            f.path().display().to_string(),
            "-p".to_string(),
            "samples:=1000".to_string(),
            "-p".to_string(),
            "frame:=42".to_string(),
        ])
        .unwrap();
        let (p, warnings) =
            Params::load(&specs(), &args, "/ns/capmap_server", "capmap_server").unwrap();
        assert_eq!(p.strings("robots"), vec!["h1", "h1_2"]);
        assert_eq!(p.f64("grid.voxel"), 1.0);
        assert_eq!(p.u64("samples").unwrap(), 1000);
        assert_eq!(p.source("samples"), "-p");
        assert!(p.bool("markers"));
        assert_eq!(p.string("frame"), "42");
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("bogus"));
    }

    #[test]
    fn wrong_types_are_errors_naming_the_parameter() {
        let args = RosArgs::parse(["--ros-args", "-p", "samples:=lots"]).unwrap();
        let e = Params::load(&specs(), &args, "/n", "n").unwrap_err();
        assert!(e.0.contains("samples") && e.0.contains("integer"), "{e}");
        let args = RosArgs::parse(["--ros-args", "-p", "robots:=g1"]).unwrap();
        let (p, _) = Params::load(&specs(), &args, "/n", "n").unwrap();
        assert_eq!(p.strings("robots"), vec!["g1"]);
        let args = RosArgs::parse(["--ros-args", "-p", "samples:=-4"]).unwrap();
        let (p, _) = Params::load(&specs(), &args, "/n", "n").unwrap();
        assert!(p.u64("samples").is_err());
    }

    #[test]
    fn node_keys() {
        assert!(key_matches("/**", "/a/b", "b"));
        assert!(key_matches("b", "/a/b", "b"));
        assert!(key_matches("/a/b", "/a/b", "b"));
        assert!(key_matches("a/b", "/a/b", "b"));
        assert!(key_matches("/**/b", "/a/b", "b"));
        assert!(!key_matches("/c/b", "/a/b", "b"));
        assert!(!key_matches("c", "/a/b", "b"));
    }

    /// An endless params file (`--params-file /dev/zero`) is refused, not read until memory runs
    /// out.
    #[test]
    fn endless_and_deeply_nested_params_files_are_refused() {
        let e = read_params_file(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("larger than 1048576 bytes"), "{e}");
        let deep = "a: ".to_string() + &"[".repeat(100_000);
        let e = file_values(&deep, Path::new("p.yaml"), "/n", "n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("collections nested deeper than 64"), "{e}");
    }
}
