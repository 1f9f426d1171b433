//! The scene of a plan as one `visualization_msgs/MarkerArray` (`~/scene`), every marker in a frame
//! of the plan's `/tf_static`:
//!
//! | ns | frame | marker |
//! |---|---|---|
//! | (first) | | `DELETEALL`: the previous plan's markers go |
//! | `table` | `table` | the top (CUBE, id 0) and the pedestal (id 1) |
//! | `patient` | `table` | each solid: a box as a CUBE, a capsule as a CYLINDER and two SPHEREs |
//! | `ports` | `port_<id>` | a SPHERE at each RCM (id = port id) |
//! | `cones` | `table` | each port's task-space cone (LINE_LIST: the rims at `r_min`, `r_max` and generators; id = port id) |
//! | `shafts` | `<h>/<side>_tool_base` | each arm at an IK solution: the shaft from the tool base along +x, `shaft_length` long (LINE_LIST) |

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::TAU;
use trocar::task::cone::Cone;
use trocar::task::procedure::Procedure;
use trocar::task::table::Solid;
use trocar_msgs::{
    builtin_interfaces::Time,
    geometry_msgs::{Point, Vector3 as MVector3},
    std_msgs::{ColorRGBA, Header},
    visualization_msgs::{Marker, MarkerArray},
};
use trocar_node::convert::pose_from_iso;

/// Segments of a cone's rim circles.
const RIM_SEGMENTS: usize = 32;
/// Generator lines of a cone.
const GENERATORS: usize = 8;
/// Width of the cone and shaft lines (m).
const LINE_WIDTH: f64 = 0.004;
/// Diameter of the port spheres (m).
const PORT_DIAMETER: f64 = 0.02;

const TABLE: ColorRGBA = ColorRGBA::new(0.55, 0.58, 0.62, 1.0);
const PATIENT: ColorRGBA = ColorRGBA::new(0.93, 0.76, 0.65, 0.8);
const PORT: ColorRGBA = ColorRGBA::new(0.9, 0.15, 0.1, 1.0);
const CONE: ColorRGBA = ColorRGBA::new(0.2, 0.5, 0.95, 0.8);
const SHAFT: ColorRGBA = ColorRGBA::new(0.1, 0.1, 0.1, 1.0);

/// A tool shaft to draw: the frame of its tool base and its length.
pub struct Shaft {
    pub tool_base_frame: String,
    pub length: f64,
}

/// Builds the markers of one message.
struct Scene {
    stamp: Time,
    markers: Vec<Marker>,
}

impl Scene {
    fn add(&mut self, frame: &str, ns: &str, id: i32, shape: i32, color: ColorRGBA) -> &mut Marker {
        self.markers.push(Marker {
            header: Header::new(self.stamp, frame),
            ns: ns.into(),
            id,
            r#type: shape,
            action: Marker::ADD,
            pose: pose_from_iso(&Isometry3::identity()),
            scale: MVector3::new(1.0, 1.0, 1.0),
            color,
            ..Default::default()
        });
        self.markers.last_mut().expect("just pushed")
    }

    /// A box, or a capsule as a cylinder and two spheres, in `frame`.
    fn solid(&mut self, frame: &str, ns: &str, next_id: &mut i32, solid: &Solid, color: ColorRGBA) {
        let mut id = || {
            *next_id += 1;
            *next_id - 1
        };
        match solid {
            Solid::Box {
                centre,
                half_extents,
            } => {
                let m = self.add(frame, ns, id(), Marker::CUBE, color);
                m.pose = pose_from_iso(&Isometry3::translation(centre.x, centre.y, centre.z));
                let s = half_extents * 2.0;
                m.scale = MVector3::new(s.x, s.y, s.z);
            }
            Solid::Capsule { a, b, radius } => {
                let d = 2.0 * radius;
                let axis = b - a;
                if axis.norm() > 0.0 {
                    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &axis)
                        .unwrap_or_else(|| {
                            UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                std::f64::consts::PI,
                            )
                        });
                    let mid = (a + b) / 2.0;
                    let m = self.add(frame, ns, id(), Marker::CYLINDER, color.clone());
                    m.pose = pose_from_iso(&Isometry3::from_parts(Translation3::from(mid), rot));
                    m.scale = MVector3::new(d, d, axis.norm());
                }
                for end in [a, b] {
                    let m = self.add(frame, ns, id(), Marker::SPHERE, color.clone());
                    m.pose = pose_from_iso(&Isometry3::translation(end.x, end.y, end.z));
                    m.scale = MVector3::new(d, d, d);
                }
            }
        }
    }

    fn table_and_patient(&mut self, procedure: &Procedure) {
        let top = procedure.table.top;
        let mut id = 0;
        let slab = Solid::Box {
            centre: Vector3::new(0.0, 0.0, -top.thickness / 2.0),
            half_extents: Vector3::new(top.length, top.width, top.thickness) / 2.0,
        };
        self.solid("table", "table", &mut id, &slab, TABLE);
        self.solid("table", "table", &mut id, &procedure.table.base, TABLE);
        let mut id = 0;
        for body in &procedure.patient {
            self.solid("table", "patient", &mut id, &body.solid, PATIENT);
        }
    }

    /// The rims at `r_min` and `r_max` and [`GENERATORS`] lines between them, in the cone's frame.
    fn cone(&mut self, id: i32, cone: &Cone) {
        let axis = cone.axis.into_inner();
        let u = axis
            .cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or_else(|| axis.cross(&Vector3::y()).normalize());
        let v = axis.cross(&u);
        let tan = cone.half_angle.tan();
        let at = |depth: f64, k: usize, n: usize| -> Point {
            let phi = TAU * k as f64 / n as f64;
            let p = cone.apex + axis * depth + (u * phi.cos() + v * phi.sin()) * depth * tan;
            Point::new(p.x, p.y, p.z)
        };
        let mut points = Vec::new();
        for depth in [cone.r_min, cone.r_max] {
            for k in 0..RIM_SEGMENTS {
                points.push(at(depth, k, RIM_SEGMENTS));
                points.push(at(depth, k + 1, RIM_SEGMENTS));
            }
        }
        for k in 0..GENERATORS {
            points.push(at(cone.r_min, k, GENERATORS));
            points.push(at(cone.r_max, k, GENERATORS));
        }
        let m = self.add("table", "cones", id, Marker::LINE_LIST, CONE);
        m.scale = MVector3::new(LINE_WIDTH, 0.0, 0.0);
        m.points = points;
    }
}

/// The scene markers (see the module docs); `ports` are the ids placed on `/tf_static`.
pub fn scene(procedure: &Procedure, ports: &[usize], shafts: &[Shaft], stamp: Time) -> MarkerArray {
    let mut s = Scene {
        stamp,
        markers: vec![Marker {
            header: Header::new(stamp, "world"),
            action: Marker::DELETEALL,
            pose: pose_from_iso(&Isometry3::identity()),
            ..Default::default()
        }],
    };
    s.table_and_patient(procedure);
    for port in procedure.ports.iter().filter(|p| ports.contains(&p.id)) {
        let id = port.id as i32;
        let m = s.add(
            &format!("port_{}", port.id),
            "ports",
            id,
            Marker::SPHERE,
            PORT,
        );
        m.scale = MVector3::new(PORT_DIAMETER, PORT_DIAMETER, PORT_DIAMETER);
        s.cone(id, &port.cone);
    }
    for (i, shaft) in shafts.iter().enumerate() {
        let m = s.add(
            &shaft.tool_base_frame,
            "shafts",
            i as i32,
            Marker::LINE_LIST,
            SHAFT,
        );
        m.scale = MVector3::new(LINE_WIDTH, 0.0, 0.0);
        m.points = vec![
            Point::new(0.0, 0.0, 0.0),
            Point::new(shaft.length, 0.0, 0.0),
        ];
    }
    MarkerArray { markers: s.markers }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_marker_is_placed_in_a_frame_and_each_kind_is_there() {
        let p = Procedure::load_named("cholecystectomy").unwrap();
        let ids: Vec<usize> = p.ports.iter().map(|p| p.id).collect();
        let shafts = [Shaft {
            tool_base_frame: "g1_0/left_tool_base".into(),
            length: 0.3,
        }];
        let a = scene(&p, &ids, &shafts, Time::default());
        assert_eq!(a.markers[0].action, Marker::DELETEALL);
        let count = |ns: &str| a.markers.iter().filter(|m| m.ns == ns).count();
        assert_eq!(count("table"), 2);
        assert!(count("patient") >= p.patient.len());
        assert_eq!(count("ports"), ids.len());
        assert_eq!(count("cones"), ids.len());
        assert_eq!(count("shafts"), 1);
        for m in &a.markers[1..] {
            assert!(!m.header.frame_id.is_empty(), "{} {}", m.ns, m.id);
            let q = &m.pose.orientation;
            let n = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
            assert!((n - 1.0).abs() < 1e-9, "{} {}", m.ns, m.id);
        }
        let mut keys: Vec<(String, i32)> = a.markers[1..]
            .iter()
            .map(|m| (m.ns.clone(), m.id))
            .collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), a.markers.len() - 1, "(ns, id) pairs repeat");
    }

    #[test]
    fn cone_rims_lie_on_the_cone() {
        let p = Procedure::load_named("cholecystectomy").unwrap();
        let cone = &p.ports[0].cone;
        let mut s = Scene {
            stamp: Time::default(),
            markers: vec![],
        };
        s.cone(1, cone);
        for pt in &s.markers[0].points {
            let d = Vector3::new(pt.x, pt.y, pt.z) - cone.apex;
            let along = d.dot(&cone.axis);
            if d.norm() < 1e-12 {
                continue; // the apex (r_min = 0)
            }
            let angle = (along / d.norm()).acos();
            assert!((angle - cone.half_angle).abs() < 1e-9);
            assert!(along > cone.r_min - 1e-9 && along < cone.r_max + 1e-9);
        }
    }
}
