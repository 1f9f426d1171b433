//! ROS 2 name resolution for topics, services and actions (design.ros2.org "Topic and Service names"):
//! `~` and `~/x` expand to the node's private namespace, relative names are prefixed with the node's
//! namespace, absolute names stay; then the first matching remap rule (`-r from:=to`, `from` expanded the
//! same way) replaces the name.

use crate::args::Remap;
use ros2_client::Name;

/// A name that cannot be resolved or is not a valid ROS name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid ROS name '{name}': {why}")]
pub struct NameError {
    pub name: String,
    pub why: String,
}

/// The node's namespace, name and remap rules.
#[derive(Debug, Clone)]
pub struct Names {
    /// Starts with `/`, no trailing `/` (except the root namespace `/`).
    pub namespace: String,
    pub node: String,
    remaps: Vec<(String, String)>,
}

fn check_tokens(full: &str) -> Result<(), String> {
    let body = full
        .strip_prefix('/')
        .ok_or("not absolute after expansion")?;
    if body.is_empty() {
        return Err("empty name".into());
    }
    for tok in body.split('/') {
        let mut chars = tok.chars();
        match chars.next() {
            None => return Err("empty token (double or trailing '/')".into()),
            Some(c) if c.is_ascii_alphabetic() || c == '_' => {}
            Some(c) => return Err(format!("token '{tok}' starts with '{c}'")),
        }
        if let Some(c) = tok
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_'))
        {
            return Err(format!("character '{c}' in token '{tok}'"));
        }
        if tok.contains("__") {
            return Err(format!("'__' in token '{tok}'"));
        }
    }
    Ok(())
}

impl Names {
    /// Names of node `node` in `namespace` with the rules of `remaps` that apply to it. Remap rules that do
    /// not expand are an error.
    pub fn new(namespace: &str, node: &str, remaps: &[Remap]) -> Result<Names, NameError> {
        let mut names = Names {
            namespace: namespace.to_string(),
            node: node.to_string(),
            remaps: Vec::new(),
        };
        check_tokens(&names.private()).map_err(|why| NameError {
            name: names.private(),
            why,
        })?;
        let mut rules = Vec::new();
        for r in remaps {
            if r.node.as_deref().is_some_and(|n| n != node) {
                continue;
            }
            rules.push((names.expand(&r.from)?, names.expand(&r.to)?));
        }
        names.remaps = rules;
        Ok(names)
    }

    /// `/ns/node`.
    pub fn private(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.node)
        } else {
            format!("{}/{}", self.namespace, self.node)
        }
    }

    /// Fully qualified node name (same as [`Self::private`]).
    pub fn fully_qualified(&self) -> String {
        self.private()
    }

    /// Expansion without remapping.
    pub fn expand(&self, name: &str) -> Result<String, NameError> {
        let err = |why: String| NameError {
            name: name.to_string(),
            why,
        };
        let full = if name == "~" {
            self.private()
        } else if let Some(rest) = name.strip_prefix("~/") {
            format!("{}/{rest}", self.private())
        } else if name.starts_with('/') {
            name.to_string()
        } else if name.starts_with('~') {
            return Err(err("'~' must be followed by '/'".into()));
        } else if self.namespace == "/" {
            format!("/{name}")
        } else {
            format!("{}/{name}", self.namespace)
        };
        check_tokens(&full).map_err(err)?;
        Ok(full)
    }

    /// Expansion, then the first matching remap rule.
    pub fn resolve(&self, name: &str) -> Result<String, NameError> {
        let full = self.expand(name)?;
        Ok(self
            .remaps
            .iter()
            .find(|(from, _)| *from == full)
            .map_or(full, |(_, to)| to.clone()))
    }

    /// [`Self::resolve`] as a ros2-client [`Name`] (absolute).
    pub fn ros(&self, name: &str) -> Result<Name, NameError> {
        let full = self.resolve(name)?;
        Name::parse(&full).map_err(|e| NameError {
            name: full.clone(),
            why: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn remap(from: &str, to: &str) -> Remap {
        Remap {
            node: None,
            from: from.into(),
            to: to.into(),
        }
    }

    #[test]
    fn expands_private_relative_and_absolute_names() {
        let n = Names::new("/or1", "placement", &[]).unwrap();
        assert_eq!(n.expand("~/plan").unwrap(), "/or1/placement/plan");
        assert_eq!(n.expand("tf").unwrap(), "/or1/tf");
        assert_eq!(n.expand("/tf_static").unwrap(), "/tf_static");
        let root = Names::new("/", "capmap_server", &[]).unwrap();
        assert_eq!(
            root.expand("~/metadata").unwrap(),
            "/capmap_server/metadata"
        );
        assert_eq!(root.expand("x").unwrap(), "/x");
        assert!(root.expand("~x").is_err());
        assert!(root.expand("a//b").is_err());
        assert!(root.expand("9lives").is_err());
    }

    #[test]
    fn remaps_match_the_expanded_name() {
        let rules = [
            remap("~/metadata", "/maps/meta"),
            remap("/tf_static", "tf_static_relative"),
            Remap {
                node: Some("other".into()),
                from: "x".into(),
                to: "/y".into(),
            },
        ];
        let n = Names::new("/ns", "capmap_server", &rules).unwrap();
        assert_eq!(n.resolve("~/metadata").unwrap(), "/maps/meta");
        assert_eq!(
            n.resolve("/ns/capmap_server/metadata").unwrap(),
            "/maps/meta"
        );
        assert_eq!(n.resolve("/tf_static").unwrap(), "/ns/tf_static_relative");
        assert_eq!(n.resolve("x").unwrap(), "/ns/x");
        let name = n.ros("~/markers").unwrap();
        assert_eq!(name.to_string(), "/ns/capmap_server/markers");
        assert!(name.is_absolute());
    }
}
