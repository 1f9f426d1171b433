//! URDF parsing (urdf-rs) with the quirks of real files tolerated, and the checked kinematic tree.

use super::limits::{
    bound_text, check_angles, check_lengths, joint_bound, scan_xml, within, MAX_URDF_BYTES,
};
use super::RobotError;
use crate::geometry::iso_xyz_rpy;
use nalgebra::{Isometry3, Unit, Vector3};
use std::collections::HashMap;

/// Give every `<material>` element without a `name` attribute a unique one.
///
/// Unitree's H1-2 description has such materials inside `<visual>`; urdfdom and urdf-rs reject them,
/// although they carry only a colour. The name is irrelevant to kinematics and collision.
///
/// ```
/// let s = trocar::robot::sanitize_urdf(r#"<robot name="r"><material><color rgba="1 1 1 1"/></material></robot>"#);
/// assert!(s.contains(r#"<material name="trocar_unnamed_material_0">"#));
/// ```
pub fn sanitize_urdf(xml: &str) -> String {
    let mut out = String::with_capacity(xml.len() + 64);
    let mut rest = xml;
    let mut n = 0;
    while let Some(pos) = rest.find("<material") {
        let (head, tail) = rest.split_at(pos);
        out.push_str(head);
        let after = &tail["<material".len()..];
        // Only the element itself (not e.g. `<materials>`): next char must end the tag name.
        let is_elem = after.starts_with(|c: char| c == '>' || c == '/' || c.is_whitespace());
        let tag_end = after.find('>').unwrap_or(after.len());
        let has_name = after[..tag_end].contains("name=");
        out.push_str("<material");
        if is_elem && !has_name {
            out.push_str(&format!(" name=\"trocar_unnamed_material_{n}\""));
            n += 1;
        }
        rest = after;
    }
    out.push_str(rest);
    out
}

/// Parse URDF text into urdf-rs types, tolerating unnamed materials. The text's size, element
/// nesting and link and joint counts are bounded first ([`MAX_URDF_BYTES`], [`MAX_XML_DEPTH`],
/// [`MAX_LINKS`]): the parser recurses per nesting level.
///
/// [`MAX_XML_DEPTH`]: super::limits::MAX_XML_DEPTH
/// [`MAX_LINKS`]: super::limits::MAX_LINKS
pub fn parse_urdf(xml: &str) -> Result<urdf_rs::Robot, RobotError> {
    if xml.len() as u64 > MAX_URDF_BYTES {
        return Err(RobotError::UrdfSyntax(format!(
            "text larger than {MAX_URDF_BYTES} bytes"
        )));
    }
    scan_xml(xml)?;
    urdf_rs::read_from_string(&sanitize_urdf(xml))
        .map_err(|e| RobotError::UrdfSyntax(e.to_string()))
}

/// Kind of a tree joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Prismatic,
    Fixed,
}

/// A joint of the checked tree.
#[derive(Debug, Clone)]
pub struct TreeJoint {
    pub name: String,
    pub kind: JointKind,
    pub parent: usize,
    pub child: usize,
    pub parent_from_joint: Isometry3<f64>,
    pub axis: Unit<Vector3<f64>>,
    pub lower: f64,
    pub upper: f64,
}

/// A URDF checked to be a tree of supported joints: links by index, each with at most one parent joint.
#[derive(Debug, Clone)]
pub struct UrdfTree {
    pub robot: urdf_rs::Robot,
    pub link_names: Vec<String>,
    pub link_index: HashMap<String, usize>,
    pub joints: Vec<TreeJoint>,
    pub joint_index: HashMap<String, usize>,
    /// For each link, the index of its parent joint (None for the root).
    pub parent_joint: Vec<Option<usize>>,
    /// Every link, each after its parent.
    order: Vec<usize>,
}

impl UrdfTree {
    /// Parse and check: every joint references existing links, no link has two parents, no cycles,
    /// only revolute/continuous/prismatic/fixed joints, origins and limits within the physical
    /// bounds of [`super::limits`], lower ≤ upper, and non-zero axes.
    pub fn from_xml(xml: &str) -> Result<Self, RobotError> {
        Self::from_robot(parse_urdf(xml)?)
    }

    pub fn from_robot(robot: urdf_rs::Robot) -> Result<Self, RobotError> {
        let link_names: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
        let mut link_index = HashMap::new();
        for (i, n) in link_names.iter().enumerate() {
            if link_index.insert(n.clone(), i).is_some() {
                return Err(RobotError::UrdfSyntax(format!(
                    "link '{n}' is defined twice"
                )));
            }
        }
        let mut joints = Vec::with_capacity(robot.joints.len());
        let mut joint_index = HashMap::new();
        let mut parent_joint: Vec<Option<usize>> = vec![None; link_names.len()];
        for j in &robot.joints {
            let find = |link: &str| {
                link_index
                    .get(link)
                    .copied()
                    .ok_or_else(|| RobotError::MissingLink {
                        joint: j.name.clone(),
                        link: link.to_string(),
                    })
            };
            let parent = find(&j.parent.link)?;
            let child = find(&j.child.link)?;
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    JointKind::Revolute
                }
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(RobotError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            };
            let xyz = *j.origin.xyz;
            let rpy = *j.origin.rpy;
            let axis = Vector3::from(*j.axis.xyz);
            let bad = |message: String| RobotError::BadJoint {
                joint: j.name.clone(),
                message,
            };
            check_lengths("origin.xyz", &xyz)
                .and_then(|()| check_angles("origin.rpy", &rpy))
                .map_err(bad)?;
            let norm = axis.norm();
            if kind != JointKind::Fixed && !(norm.is_finite() && norm > 1e-9) {
                return Err(bad(format!(
                    "axis: {:?} is zero or not finite",
                    *j.axis.xyz
                )));
            }
            let (lower, upper) = match j.joint_type {
                urdf_rs::JointType::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
                _ => (j.limit.lower, j.limit.upper),
            };
            if kind != JointKind::Fixed {
                let (max, unit) = joint_bound(kind);
                for (field, v) in [("limit.lower", lower), ("limit.upper", upper)] {
                    if !within(v, max) {
                        return Err(bad(format!(
                            "{field}: {v:?} is not a number within {}",
                            bound_text(max, unit)
                        )));
                    }
                }
                if lower > upper {
                    return Err(bad(format!("limit: lower {lower:?} > upper {upper:?}")));
                }
            }
            let ji = joints.len();
            if let Some(prev) = parent_joint[child] {
                return Err(RobotError::MultipleParents {
                    link: j.child.link.clone(),
                    first: robot.joints[prev].name.clone(),
                    second: j.name.clone(),
                });
            }
            parent_joint[child] = Some(ji);
            if joint_index.insert(j.name.clone(), ji).is_some() {
                return Err(bad("joint is defined twice".into()));
            }
            joints.push(TreeJoint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                parent_from_joint: iso_xyz_rpy(xyz, rpy),
                axis: Unit::new_normalize(if kind == JointKind::Fixed {
                    Vector3::z()
                } else {
                    axis
                }),
                lower,
                upper,
            });
        }
        let order = parents_first(&link_names, &joints, &parent_joint)?;
        Ok(UrdfTree {
            robot,
            link_names,
            link_index,
            joints,
            joint_index,
            parent_joint,
            order,
        })
    }

    pub fn link(&self, name: &str) -> Result<usize, RobotError> {
        self.link_index
            .get(name)
            .copied()
            .ok_or_else(|| RobotError::UnknownLink(name.to_string()))
    }

    /// Joints from `base` down to `tip`, in order (root side first).
    pub fn path(&self, base: usize, tip: usize) -> Result<Vec<usize>, RobotError> {
        let mut path = Vec::new();
        let mut link = tip;
        while link != base {
            match self.parent_joint[link] {
                Some(j) => {
                    path.push(j);
                    link = self.joints[j].parent;
                }
                None => {
                    return Err(RobotError::NotDescendant {
                        base: self.link_names[base].clone(),
                        tip: self.link_names[tip].clone(),
                    })
                }
            }
        }
        path.reverse();
        Ok(path)
    }

    /// Pose of every link in the frame of `base`, with joint values from `value(joint)`;
    /// links that are not descendants of `base` get `None`.
    pub fn link_poses(
        &self,
        base: usize,
        value: impl Fn(&TreeJoint) -> f64,
    ) -> Vec<Option<Isometry3<f64>>> {
        let mut poses: Vec<Option<Isometry3<f64>>> = vec![None; self.link_names.len()];
        poses[base] = Some(Isometry3::identity());
        // Parents first: one pass, no recursion however long the chains.
        for &l in &self.order {
            if l == base {
                continue;
            }
            poses[l] = self.parent_joint[l].and_then(|ji| {
                let j = &self.joints[ji];
                poses[j.parent].map(|p| p * j.parent_from_joint * j.motion(value(j)))
            });
        }
        poses
    }
}

/// Every link, each after its parent, or the cycle: one walk up from each link, stopping at a
/// link already placed, so each link is visited a bounded number of times (linear in the tree).
fn parents_first(
    link_names: &[String],
    joints: &[TreeJoint],
    parent_joint: &[Option<usize>],
) -> Result<Vec<usize>, RobotError> {
    const NEW: u8 = 0;
    const ON_WALK: u8 = 1;
    const PLACED: u8 = 2;
    let mut state = vec![NEW; link_names.len()];
    let mut order = Vec::with_capacity(link_names.len());
    let mut walk = Vec::new();
    for start in 0..link_names.len() {
        let mut link = start;
        while state[link] == NEW {
            state[link] = ON_WALK;
            walk.push(link);
            match parent_joint[link] {
                Some(j) => link = joints[j].parent,
                None => break,
            }
        }
        // Back at a link of this walk that has a parent: the walk went round.
        if state[link] == ON_WALK && parent_joint[link].is_some() {
            return Err(RobotError::Cycle(link_names[link].clone()));
        }
        while let Some(l) = walk.pop() {
            state[l] = PLACED;
            order.push(l);
        }
    }
    Ok(order)
}

impl TreeJoint {
    /// The joint's own motion at value `q` (identity for fixed joints).
    pub fn motion(&self, q: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Fixed => Isometry3::identity(),
            JointKind::Revolute => Isometry3::rotation(self.axis.into_inner() * q),
            JointKind::Prismatic => {
                Isometry3::translation(self.axis.x * q, self.axis.y * q, self.axis.z * q)
            }
        }
    }
}
