//! A placed humanoid the robot_state_publisher way: its URDF (`<h>/robot_description`) and the
//! planned posture (`<h>/joint_states`).
//!
//! The URDF is written from the robot model the planner loaded (`robots/<name>/*.urdf` through
//! [`trocar::robot::Robot`]), with every link **and joint** named `<h>/<name>` (tf_prefix style: the
//! links are the TF frames of the placement's `/tf_static`; prefixed joints keep the joint states of
//! several humanoids apart when merged). Changes that make it readable by standard URDF parsers and
//! visible in RViz:
//!
//! | what | why |
//! |---|---|
//! | each `<capsule>` becomes a `<cylinder>` and two `<sphere>`s (same solid) | `capsule` is a urdf-rs extension; urdfdom and urdf_parser_py refuse it |
//! | links without `<visual>` get their collision geometry as visuals | the models are collision primitives only; RViz draws visuals |
//! | a relative mesh path becomes `package://trocar/robots/<robot>/<path>` | the shipped models' convex hulls (`robots/<robot>/hulls/`), found where the colcon install puts `robots/` |
//! | a fixed joint `<h>/<side>_ee_joint` adds link `<h>/<side>_ee` (tip link · `ee_offset`) | the end-effector frames of `/tf_static` |

use nalgebra::{Point3, Vector3};
use std::fmt::Write;
use trocar::geometry::iso_xyz_rpy;
use trocar::robot::{Robot, Side};
use trocar_msgs::{builtin_interfaces::Time, sensor_msgs::JointState, std_msgs::Header};
use urdf_rs::{Geometry, Joint, JointType, Link, Pose};

/// Colour of the generated visuals (RGBA).
const VISUAL_RGBA: &str = "0.72 0.74 0.78 1";

/// `<h>/<name>`.
fn prefixed(prefix: &str, name: &str) -> String {
    format!("{prefix}/{name}")
}

/// XML attribute text.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

fn triple(v: &[f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

fn origin(xyz: &[f64; 3], rpy: &[f64; 3]) -> String {
    format!("<origin xyz=\"{}\" rpy=\"{}\"/>", triple(xyz), triple(rpy))
}

/// One standard shape at `xyz`, `rpy` (of its parent link).
struct Part {
    xyz: [f64; 3],
    rpy: [f64; 3],
    geometry: String,
}

/// A geometry as standard URDF parts: a capsule as a cylinder and its two end spheres; a mesh by
/// a URI under `package_dir` (`package://…`) when its path is relative.
fn parts(pose: &Pose, geometry: &Geometry, package_dir: &str) -> Vec<Part> {
    let (xyz, rpy) = (pose.xyz.0, pose.rpy.0);
    let part = |xyz, geometry| Part { xyz, rpy, geometry };
    match geometry {
        Geometry::Box { size } => vec![part(xyz, format!("<box size=\"{}\"/>", triple(&size.0)))],
        Geometry::Cylinder { radius, length } => vec![part(
            xyz,
            format!("<cylinder radius=\"{radius}\" length=\"{length}\"/>"),
        )],
        Geometry::Sphere { radius } => vec![part(xyz, format!("<sphere radius=\"{radius}\"/>"))],
        Geometry::Capsule { radius, length } => {
            let link_from_shape = iso_xyz_rpy(xyz, rpy);
            let end = |z: f64| {
                let c = link_from_shape * Point3::from(Vector3::new(0.0, 0.0, z));
                part([c.x, c.y, c.z], format!("<sphere radius=\"{radius}\"/>"))
            };
            vec![
                part(
                    xyz,
                    format!("<cylinder radius=\"{radius}\" length=\"{length}\"/>"),
                ),
                end(length / 2.0),
                end(-length / 2.0),
            ]
        }
        Geometry::Mesh { filename, scale } => {
            let uri = if filename.contains("://") || filename.starts_with('/') {
                filename.clone()
            } else {
                format!("{package_dir}/{filename}")
            };
            let scale = scale.map_or(String::new(), |s| format!(" scale=\"{}\"", triple(&s.0)));
            vec![part(
                xyz,
                format!("<mesh filename=\"{}\"{scale}/>", escape(&uri)),
            )]
        }
    }
}

fn write_link(out: &mut String, prefix: &str, link: &Link, package_dir: &str) {
    let name = escape(&prefixed(prefix, &link.name));
    let collisions: Vec<Part> = link
        .collision
        .iter()
        .flat_map(|c| parts(&c.origin, &c.geometry, package_dir))
        .collect();
    let visuals: Vec<Part> = if link.visual.is_empty() {
        link.collision
            .iter()
            .flat_map(|c| parts(&c.origin, &c.geometry, package_dir))
            .collect()
    } else {
        link.visual
            .iter()
            .flat_map(|v| parts(&v.origin, &v.geometry, package_dir))
            .collect()
    };
    if visuals.is_empty() && collisions.is_empty() {
        let _ = writeln!(out, "  <link name=\"{name}\"/>");
        return;
    }
    let _ = writeln!(out, "  <link name=\"{name}\">");
    for v in &visuals {
        let _ = writeln!(
            out,
            "    <visual>{}<geometry>{}</geometry><material name=\"{}\"/></visual>",
            origin(&v.xyz, &v.rpy),
            v.geometry,
            escape(&prefixed(prefix, "trocar_grey"))
        );
    }
    for c in &collisions {
        let _ = writeln!(
            out,
            "    <collision>{}<geometry>{}</geometry></collision>",
            origin(&c.xyz, &c.rpy),
            c.geometry
        );
    }
    let _ = writeln!(out, "  </link>");
}

fn joint_type(kind: &JointType) -> &'static str {
    match kind {
        JointType::Revolute => "revolute",
        JointType::Continuous => "continuous",
        JointType::Prismatic => "prismatic",
        JointType::Fixed => "fixed",
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
    }
}

fn write_joint(out: &mut String, prefix: &str, j: &Joint) {
    let p = |n: &str| escape(&prefixed(prefix, n));
    let _ = write!(
        out,
        "  <joint name=\"{}\" type=\"{}\">{}<parent link=\"{}\"/><child link=\"{}\"/>",
        p(&j.name),
        joint_type(&j.joint_type),
        origin(&j.origin.xyz.0, &j.origin.rpy.0),
        p(&j.parent.link),
        p(&j.child.link)
    );
    if j.joint_type != JointType::Fixed {
        let l = &j.limit;
        let _ = write!(
            out,
            "<axis xyz=\"{}\"/><limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
            triple(&j.axis.xyz.0),
            l.lower,
            l.upper,
            l.effort,
            l.velocity
        );
    }
    if let Some(m) = &j.mimic {
        let _ = write!(
            out,
            "<mimic joint=\"{}\" multiplier=\"{}\" offset=\"{}\"/>",
            p(&m.joint),
            m.multiplier.unwrap_or(1.0),
            m.offset.unwrap_or(0.0)
        );
    }
    let _ = writeln!(out, "</joint>");
}

/// The URDF of `robot` with every link and joint prefixed `<prefix>/`, and the links
/// `<prefix>/<side>_ee` (see the module docs).
pub fn robot_description(robot: &Robot, prefix: &str) -> String {
    let urdf = &robot.tree.robot;
    let mut out = String::with_capacity(64 * 1024);
    let urdf_dir = robot
        .config
        .urdf
        .parent()
        .unwrap_or(std::path::Path::new(""));
    let package_dir = format!("package://trocar/robots/{}", robot.name())
        + &urdf_dir
            .to_str()
            .filter(|d| !d.is_empty())
            .map_or(String::new(), |d| format!("/{d}"));
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let source = robot
        .config
        .urdf
        .file_name()
        .unwrap_or_default()
        .to_string_lossy();
    let comment = format!(
        "trocar: robot '{}' placed as '{prefix}', written from {source} by the placement node",
        robot.name()
    );
    // `--` may not stand inside an XML comment.
    let _ = writeln!(out, "<!-- {} -->", escape(&comment).replace("--", "- -"));
    let _ = writeln!(out, "<robot name=\"{}\">", escape(prefix));
    let _ = writeln!(
        out,
        "  <material name=\"{}\"><color rgba=\"{VISUAL_RGBA}\"/></material>",
        escape(&prefixed(prefix, "trocar_grey"))
    );
    for link in &urdf.links {
        write_link(&mut out, prefix, link, &package_dir);
    }
    for j in &urdf.joints {
        write_joint(&mut out, prefix, j);
    }
    for side in Side::BOTH {
        let arm = robot.config.arm(side);
        let ee = prefixed(prefix, &format!("{side}_ee"));
        let _ = writeln!(out, "  <link name=\"{}\"/>", escape(&ee));
        let _ = writeln!(
            out,
            "  <joint name=\"{}_joint\" type=\"fixed\">{}<parent link=\"{}\"/><child link=\"{}\"/></joint>",
            escape(&ee),
            origin(&arm.ee_offset.xyz, &arm.ee_offset.rpy),
            escape(&prefixed(prefix, &arm.tip_link)),
            escape(&ee)
        );
    }
    let _ = writeln!(out, "</robot>");
    out
}

/// Every moving joint of `robot` (revolute, continuous, prismatic; mimic joints are computed by
/// robot_state_publisher) named `<prefix>/<joint>`: the arms at `arms` (left, right; in the order of
/// `robot.yaml`'s `arms.<side>.joints`), every other joint at its locked value.
pub fn joint_states(robot: &Robot, prefix: &str, arms: [&[f64]; 2], stamp: Time) -> JointState {
    let mut js = JointState {
        header: Header::new(stamp, ""),
        ..Default::default()
    };
    for j in &robot.tree.robot.joints {
        if j.joint_type == JointType::Fixed || j.mimic.is_some() {
            continue;
        }
        let arm_value = Side::BOTH.iter().find_map(|&side| {
            let names = &robot.config.arm(side).joints;
            let i = names.iter().position(|n| *n == j.name)?;
            arms[side.index()].get(i).copied()
        });
        js.name.push(prefixed(prefix, &j.name));
        js.position
            .push(arm_value.unwrap_or_else(|| robot.locked_value(&j.name)));
    }
    js
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Isometry3;
    use std::collections::HashMap;
    use trocar::kinematics::{fk, ArmScratch};
    use trocar::robot::{parse_urdf, resolve_robot};

    fn load(name: &str) -> Robot {
        Robot::load(&resolve_robot(name).unwrap()).unwrap()
    }

    /// pelvis → `<side>_ee` by walking the written URDF's joints (urdf-rs parse) at `js`.
    fn urdf_fk(xml: &str, js: &JointState, from: &str, to: &str) -> Isometry3<f64> {
        let r = parse_urdf(xml).unwrap();
        let q: HashMap<&str, f64> = js
            .name
            .iter()
            .map(String::as_str)
            .zip(js.position.iter().copied())
            .collect();
        let mut link = to.to_string();
        let mut t = Isometry3::identity();
        while link != from {
            let j = r.joints.iter().find(|j| j.child.link == link).unwrap();
            let o = iso_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
            let axis = nalgebra::Unit::new_normalize(Vector3::from(j.axis.xyz.0));
            let v = q.get(j.name.as_str()).copied().unwrap_or(0.0);
            let motion = match j.joint_type {
                JointType::Revolute | JointType::Continuous => Isometry3::from_parts(
                    nalgebra::Translation3::identity(),
                    nalgebra::UnitQuaternion::from_axis_angle(&axis, v),
                ),
                JointType::Prismatic => Isometry3::from_parts(
                    nalgebra::Translation3::from(axis.into_inner() * v),
                    nalgebra::UnitQuaternion::identity(),
                ),
                _ => Isometry3::identity(),
            };
            t = o * motion * t;
            link = j.parent.link.clone();
        }
        t
    }

    #[test]
    fn every_name_is_prefixed_and_capsules_are_standard_shapes() {
        for name in ["g1", "h1", "h1_2"] {
            let robot = load(name);
            let xml = robot_description(&robot, "g1_0");
            assert!(!xml.contains("<capsule"), "{name}");
            // Every mesh is a package URI of a file the colcon install carries.
            let dir = trocar::robot::resolve_robot(name).unwrap();
            let dir = dir.parent().unwrap();
            for uri in xml.split("<mesh filename=\"").skip(1) {
                let uri = &uri[..uri.find('"').unwrap()];
                let rel = uri
                    .strip_prefix(&format!("package://trocar/robots/{name}/"))
                    .unwrap_or_else(|| panic!("{name}: {uri}"));
                assert!(dir.join(rel).is_file(), "{name}: {uri}");
            }
            // Well below the size where Fast DDS's default socket buffers drop messages.
            assert!(xml.len() < 100_000, "{name}: {} bytes", xml.len());
            let r = parse_urdf(&xml).unwrap();
            assert!(
                r.links.iter().all(|l| l.name.starts_with("g1_0/")),
                "{name}"
            );
            assert!(
                r.joints.iter().all(|j| j.name.starts_with("g1_0/")),
                "{name}"
            );
            assert_eq!(r.links.len(), robot.tree.robot.links.len() + 2, "{name}");
            for side in ["left", "right"] {
                assert!(r.links.iter().any(|l| l.name == format!("g1_0/{side}_ee")));
            }
            let capsules = robot
                .tree
                .robot
                .links
                .iter()
                .flat_map(|l| &l.collision)
                .filter(|c| matches!(c.geometry, Geometry::Capsule { .. }))
                .count();
            let collisions =
                |r: &urdf_rs::Robot| -> usize { r.links.iter().map(|l| l.collision.len()).sum() };
            assert_eq!(collisions(&r), collisions(&robot.tree.robot) + 2 * capsules);
        }
    }

    #[test]
    fn capsule_end_spheres_sit_at_the_cylinder_ends() {
        let pose = Pose {
            xyz: urdf_rs::Vec3([0.1, -0.2, 0.3]),
            rpy: urdf_rs::Vec3([0.4, -0.5, 0.6]),
        };
        let p = parts(
            &pose,
            &Geometry::Capsule {
                radius: 0.05,
                length: 0.2,
            },
            "",
        );
        assert_eq!(p.len(), 3);
        let axis = iso_xyz_rpy(pose.xyz.0, pose.rpy.0).rotation * Vector3::z();
        let a = Vector3::from(p[1].xyz) - Vector3::from(pose.xyz.0);
        assert!((a - axis * 0.1).norm() < 1e-12);
        let b = Vector3::from(p[2].xyz) - Vector3::from(pose.xyz.0);
        assert!((b + axis * 0.1).norm() < 1e-12);
    }

    #[test]
    fn relative_meshes_become_package_uris_and_others_are_kept() {
        let pose = Pose::default();
        let mesh = |f: &str| Geometry::Mesh {
            filename: f.to_string(),
            scale: None,
        };
        let uri = |f: &str| {
            parts(&pose, &mesh(f), "package://trocar/robots/g1")[0]
                .geometry
                .clone()
        };
        assert_eq!(
            uri("hulls/torso_c0.stl"),
            "<mesh filename=\"package://trocar/robots/g1/hulls/torso_c0.stl\"/>"
        );
        for kept in ["package://other/m.stl", "file:///m.stl", "/abs/m.stl"] {
            assert_eq!(uri(kept), format!("<mesh filename=\"{kept}\"/>"));
        }
    }

    #[test]
    fn urdf_at_the_joint_states_gives_the_chain_fk() {
        for name in ["g1", "h1", "h1_2"] {
            let robot = load(name);
            let xml = robot_description(&robot, "h");
            let q: Vec<Vec<f64>> = Side::BOTH
                .iter()
                .map(|&s| {
                    let c = robot.arm(s);
                    c.lower
                        .iter()
                        .zip(&c.upper)
                        .map(|(l, u)| l + 0.37 * (u - l))
                        .collect()
                })
                .collect();
            let js = joint_states(&robot, "h", [&q[0], &q[1]], Time::default());
            assert!(js.name.iter().all(|n| n.starts_with("h/")));
            assert_eq!(js.name.len(), js.position.len());
            for side in Side::BOTH {
                let chain = robot.arm(side);
                let want = fk(chain, &mut ArmScratch::new(chain), &q[side.index()]);
                let base = format!("h/{}", robot.config.base_frame);
                let got = urdf_fk(&xml, &js, &base, &format!("h/{side}_ee"));
                let dt = (got.translation.vector - want.translation.vector).norm();
                assert!(dt < 1e-9, "{name} {side}: {dt}");
                assert!(
                    got.rotation.angle_to(&want.rotation) < 1e-9,
                    "{name} {side}"
                );
            }
        }
    }

    #[test]
    fn names_are_escaped() {
        assert_eq!(escape("a<b>&\"'"), "a&lt;b&gt;&amp;&quot;&apos;");
    }
}
