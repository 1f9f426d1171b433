//! The ROS 2 command line, as rcl parses it: everything between `--ros-args` and `--` (or the end) is a
//! ROS argument; there may be several such sections. Supported:
//!
//! - `-p NAME:=VALUE`, `--param NAME:=VALUE` (VALUE is YAML: `3`, `0.5`, `true`, `[g1, h1]`, `text`)
//! - `--params-file FILE` (a ROS 2 parameters YAML)
//! - `-r [NODE:]FROM:=TO`, `--remap ...` (topic/service/action names; `__ns:=/x`, `__node:=name`, `__name:=name`)
//! - `--log-level [LOGGER:=]LEVEL` (debug, info, warn, error, fatal)
//! - `--enable-rosout-logs` / `--disable-rosout-logs`, `--enable-stdout-logs` / `--disable-stdout-logs`
//! - accepted and ignored: `-e/--enclave X`, `--log-config-file X`, `--log-file-name X`,
//!   `--enable/--disable-external-lib-logs`
//!
//! Anything outside the sections is returned in [`RosArgs::other`].

use std::path::PathBuf;

/// A remapping rule `[node:]from:=to`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// Applies only to this node name when given.
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// Severity threshold for the node's own log output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    Debug,
    Info,
    Warn,
    Error,
    Fatal,
}

impl std::str::FromStr for Level {
    type Err = ArgsError;
    fn from_str(s: &str) -> Result<Self, ArgsError> {
        match s.to_ascii_lowercase().as_str() {
            "debug" => Ok(Level::Debug),
            "info" => Ok(Level::Info),
            "warn" | "warning" => Ok(Level::Warn),
            "error" => Ok(Level::Error),
            "fatal" => Ok(Level::Fatal),
            _ => Err(ArgsError(format!(
                "--log-level: unknown level '{s}' (debug, info, warn, error, fatal)"
            ))),
        }
    }
}

/// Parsed ROS arguments.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosArgs {
    /// `-p name:=value`, in order (later ones win).
    pub params: Vec<(String, String)>,
    pub params_files: Vec<PathBuf>,
    /// Name remaps (not the special `__ns` / `__node` rules).
    pub remaps: Vec<Remap>,
    /// `__node:=` / `__name:=` (with their optional node prefix).
    pub node_name: Vec<(Option<String>, String)>,
    /// `__ns:=`.
    pub namespace: Vec<(Option<String>, String)>,
    pub log_level: Level,
    pub rosout: bool,
    pub stdout_logs: bool,
    /// Arguments outside `--ros-args` sections.
    pub other: Vec<String>,
}

impl Default for RosArgs {
    fn default() -> Self {
        RosArgs {
            params: Vec::new(),
            params_files: Vec::new(),
            remaps: Vec::new(),
            node_name: Vec::new(),
            namespace: Vec::new(),
            log_level: Level::Info,
            rosout: true,
            stdout_logs: true,
            other: Vec::new(),
        }
    }
}

/// A malformed command line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ArgsError(pub String);

fn split_assign<'a>(flag: &str, s: &'a str) -> Result<(&'a str, &'a str), ArgsError> {
    match s.split_once(":=") {
        Some((a, b)) if !a.is_empty() => Ok((a, b)),
        _ => Err(ArgsError(format!(
            "{flag}: expected NAME:=VALUE, got '{s}'"
        ))),
    }
}

impl RosArgs {
    /// Parse the process arguments (without the program name).
    pub fn from_env() -> Result<RosArgs, ArgsError> {
        RosArgs::parse(std::env::args().skip(1))
    }

    /// Parse arguments (without the program name).
    pub fn parse<I, S>(args: I) -> Result<RosArgs, ArgsError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut out = RosArgs::default();
        let mut it = args.into_iter().map(Into::into).peekable();
        let mut in_ros = false;
        while let Some(a) = it.next() {
            if !in_ros {
                if a == "--ros-args" {
                    in_ros = true;
                } else {
                    out.other.push(a);
                }
                continue;
            }
            let mut value = |flag: &str| {
                it.next()
                    .ok_or_else(|| ArgsError(format!("{flag} needs a value")))
            };
            match a.as_str() {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-p" | "--param" => {
                    let v = value(&a)?;
                    let (name, val) = split_assign(&a, &v)?;
                    out.params.push((name.to_string(), val.to_string()));
                }
                "--params-file" => out.params_files.push(PathBuf::from(value(&a)?)),
                "-r" | "--remap" => {
                    let v = value(&a)?;
                    let (lhs, to) = split_assign(&a, &v)?;
                    // An optional node-name prefix: "node:from" (but not "~/x" or a plain name).
                    let (node, from) = match lhs.split_once(':') {
                        Some((n, f)) if !n.is_empty() && !f.is_empty() => {
                            (Some(n.to_string()), f.to_string())
                        }
                        _ => (None, lhs.to_string()),
                    };
                    if to.is_empty() {
                        return Err(ArgsError(format!("{a}: empty replacement in '{v}'")));
                    }
                    match from.as_str() {
                        "__ns" => out.namespace.push((node, to.to_string())),
                        "__node" | "__name" => out.node_name.push((node, to.to_string())),
                        _ => out.remaps.push(Remap {
                            node,
                            from,
                            to: to.to_string(),
                        }),
                    }
                }
                "--log-level" => {
                    let v = value(&a)?;
                    // "logger:=level" sets one logger; we have one, so take the level.
                    let level = v.rsplit_once(":=").map_or(v.as_str(), |(_, l)| l);
                    out.log_level = level.parse()?;
                }
                "--enable-rosout-logs" => out.rosout = true,
                "--disable-rosout-logs" => out.rosout = false,
                "--enable-stdout-logs" => out.stdout_logs = true,
                "--disable-stdout-logs" => out.stdout_logs = false,
                "--enable-external-lib-logs" | "--disable-external-lib-logs" => {}
                "-e" | "--enclave" | "--log-config-file" | "--log-file-name" => {
                    value(&a)?;
                }
                other => {
                    return Err(ArgsError(format!(
                        "unknown ROS argument '{other}' (supported: -p/--param, --params-file, -r/--remap, \
                         --log-level, --enable/--disable-rosout-logs, --enable/--disable-stdout-logs, -e/--enclave)"
                    )))
                }
            }
        }
        Ok(out)
    }

    /// The node name after `__node:=` rules (the last rule for this node or for all nodes wins).
    pub fn resolved_node_name(&self, default: &str) -> String {
        last_for(&self.node_name, default).unwrap_or_else(|| default.to_string())
    }

    /// The namespace after `__ns:=` rules, normalised to start with `/` and not end with one.
    pub fn resolved_namespace(&self, node: &str, default: &str) -> String {
        let ns = last_for(&self.namespace, node).unwrap_or_else(|| default.to_string());
        let ns = format!("/{}", ns.trim_matches('/'));
        ns
    }
}

fn last_for(rules: &[(Option<String>, String)], node: &str) -> Option<String> {
    rules
        .iter()
        .rev()
        .find(|(n, _)| n.as_deref().is_none_or(|n| n == node))
        .map(|(_, v)| v.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_sections_params_remaps_and_specials() {
        let a = RosArgs::parse([
            "--quiet",
            "--ros-args",
            "-p",
            "robots:=[g1, h1]",
            "--param",
            "samples:=1000",
            "-r",
            "__ns:=/or1",
            "-r",
            "capmap_server:__node:=maps",
            "-r",
            "~/metadata:=/maps_meta",
            "--params-file",
            "x.yaml",
            "--log-level",
            "capmap_server:=debug",
            "--",
            "tail",
        ])
        .unwrap();
        assert_eq!(a.other, vec!["--quiet", "tail"]);
        assert_eq!(
            a.params,
            vec![
                ("robots".to_string(), "[g1, h1]".to_string()),
                ("samples".to_string(), "1000".to_string())
            ]
        );
        assert_eq!(a.resolved_namespace("maps", "/"), "/or1");
        assert_eq!(a.resolved_node_name("capmap_server"), "maps");
        assert_eq!(a.resolved_node_name("other"), "other");
        assert_eq!(
            a.remaps,
            vec![Remap {
                node: None,
                from: "~/metadata".into(),
                to: "/maps_meta".into()
            }]
        );
        assert_eq!(a.params_files, vec![PathBuf::from("x.yaml")]);
        assert_eq!(a.log_level, Level::Debug);
    }

    #[test]
    fn rejects_malformed_arguments() {
        assert!(RosArgs::parse(["--ros-args", "-p", "novalue"]).is_err());
        assert!(RosArgs::parse(["--ros-args", "-p"]).is_err());
        assert!(RosArgs::parse(["--ros-args", "--bogus"]).is_err());
        assert!(RosArgs::parse(["--ros-args", "--log-level", "loud"]).is_err());
        assert!(RosArgs::parse(["--ros-args", "-r", "a:="]).is_err());
    }

    #[test]
    fn namespace_is_normalised() {
        let a = RosArgs::parse(["--ros-args", "-r", "__ns:=x/y/"]).unwrap();
        assert_eq!(a.resolved_namespace("n", "/"), "/x/y");
        assert_eq!(RosArgs::default().resolved_namespace("n", "/"), "/");
    }
}
