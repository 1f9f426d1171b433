//! The bounds a robot description must keep: file sizes, XML nesting, link and joint counts,
//! physical sizes (m) and angles (rad). Checked while loading, before any third-party parser or
//! shape constructor sees a value, so that a hostile or broken file gives an error, never a
//! panic, an unbounded allocation or an endless run.

use super::urdf::JointKind;
use super::RobotError;
use std::io::Read;
use std::path::Path;

/// Largest `robot.yaml` read (bytes).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Largest URDF read (bytes).
pub const MAX_URDF_BYTES: u64 = 16 << 20;
/// Largest collision mesh file read (bytes).
pub const MAX_MESH_BYTES: u64 = 64 << 20;
/// Deepest element nesting of a URDF (real files nest about five deep).
pub const MAX_XML_DEPTH: usize = 32;
/// Most links (and most joints) of a URDF.
pub const MAX_LINKS: usize = 4096;
/// Most actuated joints of an arm (what the IK solver supports).
pub const MAX_DOF: usize = crate::linalg::MAX_DOF;
/// Largest magnitude of a length: an offset, a shape's size, a prismatic joint's travel (m).
pub const MAX_LENGTH: f64 = 100.0;
/// Largest magnitude of an angle: an rpy angle, a revolute joint's limit or value (rad; two turns).
pub const MAX_ANGLE: f64 = 4.0 * std::f64::consts::PI;
/// Largest magnitude of a mesh scale factor.
pub const MAX_MESH_SCALE: f64 = 1000.0;

/// The physical bound of a joint's value (and limits) by its kind, with its unit: [`MAX_LENGTH`]
/// m for a prismatic joint, [`MAX_ANGLE`] rad otherwise.
pub(crate) fn joint_bound(kind: JointKind) -> (f64, &'static str) {
    match kind {
        JointKind::Prismatic => (MAX_LENGTH, "m"),
        _ => (MAX_ANGLE, "rad"),
    }
}

/// The bound `max` of a magnitude as messages show it: `±4π rad`, `±100 m`.
pub(crate) fn bound_text(max: f64, unit: &str) -> String {
    if max == MAX_ANGLE && unit == "rad" {
        "±4π rad".to_string()
    } else {
        format!("±{max} {unit}")
    }
}

/// Whether `v` is finite and at most `max` in magnitude.
pub fn within(v: f64, max: f64) -> bool {
    v.is_finite() && v.abs() <= max
}

/// `Err(message)` naming `field` unless every value is finite and at most `max` in magnitude
/// (`unit` in the message).
pub fn check_all(field: &str, values: &[f64], max: f64, unit: &str) -> Result<(), String> {
    match values.iter().find(|v| !within(**v, max)) {
        None => Ok(()),
        Some(v) => Err(format!(
            "{field}: {v:?} is not a number within {}",
            bound_text(max, unit)
        )),
    }
}

/// `check_all` for lengths (m).
pub(crate) fn check_lengths(field: &str, values: &[f64]) -> Result<(), String> {
    check_all(field, values, MAX_LENGTH, "m")
}

/// `check_all` for angles (rad).
pub(crate) fn check_angles(field: &str, values: &[f64]) -> Result<(), String> {
    check_all(field, values, MAX_ANGLE, "rad")
}

/// Read at most `max` bytes of `path`; a longer file (or an endless one such as `/dev/zero`) is
/// an error naming the file and the bound, after reading `max + 1` bytes.
pub fn read_bounded(path: &Path, max: u64) -> Result<Vec<u8>, RobotError> {
    let io = |source| RobotError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    file.take(max + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > max {
        return Err(RobotError::TooLarge {
            path: path.to_path_buf(),
            max,
        });
    }
    Ok(bytes)
}

/// [`read_bounded`] as UTF-8 text.
pub(crate) fn read_text_bounded(path: &Path, max: u64) -> Result<String, RobotError> {
    String::from_utf8(read_bounded(path, max)?).map_err(|e| RobotError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    })
}

/// What [`scan_xml`] finds: the deepest element nesting and the `<link>` and `<joint>` children
/// of the root element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct XmlShape {
    pub depth: usize,
    pub links: usize,
    pub joints: usize,
}

/// Scan XML text for its element nesting and the root's `<link>` and `<joint>` children, in one
/// pass and without recursion: comments, CDATA, processing instructions and declarations are
/// skipped, quoted attribute values may hold `>`. Stops with an error naming the bound as soon
/// as the nesting passes [`MAX_XML_DEPTH`] or the links or joints pass [`MAX_LINKS`]. Malformed
/// text is left to the parser (the scan only bounds what the parser will be given).
pub fn scan_xml(xml: &str) -> Result<XmlShape, RobotError> {
    let b = xml.as_bytes();
    let find = |from: usize, pat: &[u8]| {
        b.get(from..)
            .and_then(|rest| rest.windows(pat.len()).position(|w| w == pat))
            .map(|p| from + p)
    };
    let mut shape = XmlShape {
        depth: 0,
        links: 0,
        joints: 0,
    };
    let mut depth = 0usize;
    let mut i = 0;
    while let Some(lt) = find(i, b"<") {
        let rest = &b[lt..];
        let skip_to = |pat: &[u8]| find(lt, pat).map(|e| e + pat.len());
        let next = if rest.starts_with(b"<!--") {
            skip_to(b"-->")
        } else if rest.starts_with(b"<![CDATA[") {
            skip_to(b"]]>")
        } else if rest.starts_with(b"<?") {
            skip_to(b"?>")
        } else if rest.starts_with(b"<!") || rest.starts_with(b"</") {
            if rest.starts_with(b"</") {
                depth = depth.saturating_sub(1);
            }
            skip_to(b">")
        } else {
            // An element's start tag: its name, then attributes up to the '>' outside quotes.
            let name_len = rest[1..]
                .iter()
                .position(|c| c.is_ascii_whitespace() || *c == b'/' || *c == b'>')
                .unwrap_or(rest.len() - 1);
            let name = &rest[1..1 + name_len];
            let mut quote = None;
            let mut end = None;
            for (k, &c) in rest.iter().enumerate().skip(1 + name_len) {
                match (quote, c) {
                    (None, b'"' | b'\'') => quote = Some(c),
                    (Some(q), _) if c == q => quote = None,
                    (None, b'>') => {
                        end = Some(k);
                        break;
                    }
                    _ => {}
                }
            }
            if depth == 1 {
                shape.links += (name == b"link") as usize;
                shape.joints += (name == b"joint") as usize;
                if shape.links > MAX_LINKS || shape.joints > MAX_LINKS {
                    return Err(RobotError::TooManyLinks { max: MAX_LINKS });
                }
            }
            shape.depth = shape.depth.max(depth + 1);
            if shape.depth > MAX_XML_DEPTH {
                return Err(RobotError::XmlTooDeep { max: MAX_XML_DEPTH });
            }
            end.map(|e| {
                if rest[e - 1] != b'/' {
                    depth += 1;
                }
                lt + e + 1
            })
        };
        match next {
            Some(n) => i = n,
            None => break,
        }
    }
    Ok(shape)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scan_counts_depth_links_and_joints() {
        let xml = r#"<?xml version="1.0"?>
<!-- a <comment> with <tags> -->
<robot name="r">
  <link name="a"><collision><geometry><box size="1 1 1"/></geometry></collision></link>
  <link name="b" note="x > y"/>
  <joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>
  <![CDATA[ <link> ]]>
</robot>"#;
        let s = scan_xml(xml).unwrap();
        assert_eq!(
            s,
            XmlShape {
                depth: 5,
                links: 2,
                joints: 1
            }
        );
    }

    #[test]
    fn scan_stops_at_the_depth_bound() {
        let deep = "<a>".repeat(MAX_XML_DEPTH + 1);
        assert!(matches!(
            scan_xml(&deep),
            Err(RobotError::XmlTooDeep { .. })
        ));
        let ok = "<a>".repeat(MAX_XML_DEPTH);
        assert_eq!(scan_xml(&ok).unwrap().depth, MAX_XML_DEPTH);
    }
}
