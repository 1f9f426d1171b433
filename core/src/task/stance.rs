//! The stance test of S_B in 3D: may a humanoid stand at a base pose beside the table?
//!
//! The robot's own collision shapes, arms excluded, at its locked posture ([`StanceBody`]), must keep
//! `room.table_clearance` from every solid of the scene ([`StanceScene`]): the table top (a box at
//! the candidate table height and tilt), the table's pedestal (`table.base`, a box in `T` below the
//! top) and the patient solids. Feet have no collision shapes in the models, so the body adds a
//! foot block: the floor footprint rectangle from the floor up to the lowest body shape. Feet and
//! shins may therefore go under the overhang of the top wherever the legs clear it; only the
//! pedestal stands on the floor. The arms are checked against the scene at their IK solutions,
//! not here. Two humanoids keep `robot_spacing` between their bodies ([`bodies_clear`]).
//!
//! A crouch lowers the standing body rigidly (the models have no crouch posture of their own).
//!
//! ```
//! use nalgebra::{Isometry3, Translation3, UnitQuaternion};
//! use trocar::robot::{resolve_robot, Robot};
//! use trocar::task::{procedure::Procedure, stance::{StanceBody, StanceScene}};
//! let robot = Robot::load(&resolve_robot("g1").unwrap()).unwrap();
//! let body = StanceBody::new(&robot);
//! let scene = StanceScene::new(&Procedure::load_named("cholecystectomy").unwrap());
//! let z = robot.config.standing_base_height;
//! let at = |y: f64| Isometry3::from_parts(Translation3::new(0.2, y, z), UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2));
//! assert!(!scene.clear(&body, &at(-0.3), 0.8, 0.05)); // the pelvis inside the top's edge
//! assert!(scene.clear(&body, &at(-1.0), 0.8, 0.05)); // a step back
//! ```

use super::procedure::Procedure;
use super::table::{Solid, Table};
use crate::robot::Robot;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::shape::SharedShape;

/// One solid piece of a body or of the scene, with a bounding sphere.
#[derive(Clone)]
struct Part {
    name: String,
    shape: SharedShape,
    /// Body parts: base → shape; scene solids: table → shape.
    from_shape: Isometry3<f64>,
    /// Bounding-sphere centre (same frame as `from_shape`) and radius.
    centre: Vector3<f64>,
    radius: f64,
    /// Bounding box (same frame as `from_shape`).
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl Part {
    fn new(name: String, shape: SharedShape, from_shape: Isometry3<f64>) -> Part {
        let aabb = shape.compute_local_aabb();
        let (lo, hi) = (aabb.mins, aabb.maxs);
        let local = Vector3::new(lo.x + hi.x, lo.y + hi.y, lo.z + hi.z) / 2.0;
        let radius = Vector3::new(hi.x - lo.x, hi.y - lo.y, hi.z - lo.z).norm() / 2.0;
        let placed = shape.compute_aabb(&to_pose(&from_shape));
        let v = |p: Vector| Vector3::new(p.x, p.y, p.z);
        Part {
            name,
            shape,
            centre: (from_shape * Point3::from(local)).coords,
            from_shape,
            radius,
            lo: v(placed.mins),
            hi: v(placed.maxs),
        }
    }
}

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let q = iso.rotation.quaternion();
    let t = iso.translation.vector;
    Pose::from_parts(
        Vector::new(t.x, t.y, t.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// Distance between two parts placed by `world_from_a` and `world_from_b`, or None when their
/// bounding spheres alone keep them `margin` apart.
fn near_distance(
    a: &Part,
    world_from_a: &Isometry3<f64>,
    b: &Part,
    world_from_b: &Isometry3<f64>,
    margin: f64,
) -> Option<f64> {
    let ca = world_from_a * Point3::from(a.centre);
    let cb = world_from_b * Point3::from(b.centre);
    if (ca - cb).norm() - a.radius - b.radius >= margin {
        return None;
    }
    let pa = to_pose(&(world_from_a * a.from_shape));
    let pb = to_pose(&(world_from_b * b.from_shape));
    // Every pair here is of convex primitives, which parry supports; an unsupported pair counts as
    // touching (never admitted by mistake).
    Some(
        parry3d_f64::query::distance(&pa, a.shape.as_ref(), &pb, b.shape.as_ref())
            .map_or(0.0, |d| d.distance),
    )
}

/// Distance from a body part to a scene solid, both given in the table frame (`table_from_base`
/// places the body), or None when the part's bounding sphere keeps `margin` from the solid's box.
fn scene_distance(
    part: &Part,
    table_from_base: &Isometry3<f64>,
    solid: &Part,
    margin: f64,
) -> Option<f64> {
    let c = (table_from_base * Point3::from(part.centre)).coords;
    let outside = (solid.lo - c).sup(&(c - solid.hi)).sup(&Vector3::zeros());
    if outside.norm() - part.radius >= margin {
        return None;
    }
    near_distance(part, table_from_base, solid, &Isometry3::identity(), margin)
}

/// A humanoid's body for the stance test: its collision shapes, arms excluded, at the locked
/// posture in the base frame B, and the foot block. Immutable; share it.
#[derive(Clone)]
pub struct StanceBody {
    parts: Vec<Part>,
    /// Bounding sphere of the whole body in B.
    centre: Vector3<f64>,
    radius: f64,
}

impl std::fmt::Debug for StanceBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StanceBody")
            .field("parts", &self.part_names())
            .finish()
    }
}

/// Height of the foot block when no body shape reaches lower (m).
const MIN_FOOT_HEIGHT: f64 = 0.02;

impl StanceBody {
    /// The body of `robot`: every collision shape whose link no arm joint moves, placed at the
    /// locked joint values, and the foot block.
    pub fn new(robot: &Robot) -> StanceBody {
        let tree = &robot.tree;
        let arm_joint = |name: &str| {
            crate::robot::Side::BOTH
                .iter()
                .any(|&s| robot.arm(s).joint_names.iter().any(|n| n == name))
        };
        let moved_by_arm = |mut link: usize| {
            while let Some(j) = tree.parent_joint[link] {
                if arm_joint(&tree.joints[j].name) {
                    return true;
                }
                link = tree.joints[j].parent;
            }
            false
        };
        let poses = tree.link_poses(robot.base_link, |j| robot.locked_value(&j.name));
        let mut parts = Vec::new();
        for s in &robot.shapes {
            if moved_by_arm(s.link) {
                continue;
            }
            let Some(base_from_link) = &poses[s.link] else {
                continue;
            };
            parts.push(Part::new(
                tree.link_names[s.link].clone(),
                s.shape.clone(),
                base_from_link * s.link_from_shape,
            ));
        }
        let cfg = &robot.config;
        let floor = -cfg.standing_base_height;
        let lowest = parts.iter().map(|p| p.lo.z).fold(f64::INFINITY, f64::min);
        let top = if lowest.is_finite() {
            lowest.max(floor + MIN_FOOT_HEIGHT)
        } else {
            floor + MIN_FOOT_HEIGHT
        };
        let fp = cfg.footprint;
        parts.push(Part::new(
            "feet".into(),
            SharedShape::cuboid(fp.length / 2.0, fp.width / 2.0, (top - floor) / 2.0),
            Isometry3::translation(fp.x_offset, 0.0, (top + floor) / 2.0),
        ));
        let centre = parts.iter().map(|p| p.centre).sum::<Vector3<f64>>() / parts.len() as f64;
        let radius = parts
            .iter()
            .map(|p| (p.centre - centre).norm() + p.radius)
            .fold(0.0, f64::max);
        StanceBody {
            parts,
            centre,
            radius,
        }
    }

    /// The first body part a capsule (segment `a`–`b` in B, `radius`) touches, or None when it
    /// clears them all: a tool shaft held by an arm must not pass through the robot's own body.
    pub fn segment_contact(&self, a: &Vector3<f64>, b: &Vector3<f64>, radius: f64) -> Option<&str> {
        let mid = (a + b) / 2.0;
        let half = (b - a).norm() / 2.0;
        if (mid - self.centre).norm() - half - radius >= self.radius {
            return None;
        }
        let capsule = parry3d_f64::shape::Capsule::new(
            Vector::new(a.x, a.y, a.z),
            Vector::new(b.x, b.y, b.z),
            radius,
        );
        let at = Pose::identity();
        self.parts
            .iter()
            .find(|p| {
                (p.centre - mid).norm() < p.radius + half + radius
                    && parry3d_f64::query::distance(
                        &at,
                        &capsule,
                        &to_pose(&p.from_shape),
                        p.shape.as_ref(),
                    )
                    .map_or(true, |d| d.distance <= 0.0)
            })
            .map(|p| p.name.as_str())
    }

    /// Names of the body's parts (links, and `feet`).
    pub fn part_names(&self) -> Vec<&str> {
        self.parts.iter().map(|p| p.name.as_str()).collect()
    }
}

/// Whether two bodies at their base poses keep at least `margin` between every pair of parts.
pub fn bodies_clear(
    a: &StanceBody,
    world_from_a: &Isometry3<f64>,
    b: &StanceBody,
    world_from_b: &Isometry3<f64>,
    margin: f64,
) -> bool {
    let ca = world_from_a * Point3::from(a.centre);
    let cb = world_from_b * Point3::from(b.centre);
    if (ca - cb).norm() - a.radius - b.radius >= margin {
        return true;
    }
    a.parts.iter().all(|pa| {
        b.parts.iter().all(|pb| {
            near_distance(pa, world_from_a, pb, world_from_b, margin).is_none_or(|d| d >= margin)
        })
    })
}

/// What a body meets at a base pose: the body part, the scene solid, and their distance (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub body_part: String,
    pub solid: String,
    pub distance: f64,
}

/// The procedure's solids a standing robot must clear, in the table frame `T`.
#[derive(Clone)]
pub struct StanceScene {
    table: Table,
    solids: Vec<Part>,
}

impl std::fmt::Debug for StanceScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.solids.iter().map(|s| s.name.as_str()).collect();
        f.debug_struct("StanceScene")
            .field("solids", &names)
            .finish()
    }
}

fn solid_part(name: &str, solid: &Solid) -> Part {
    match *solid {
        Solid::Box {
            centre,
            half_extents: h,
        } => Part::new(
            name.into(),
            SharedShape::cuboid(h.x, h.y, h.z),
            Isometry3::from_parts(Translation3::from(centre), UnitQuaternion::identity()),
        ),
        Solid::Capsule { a, b, radius } => Part::new(
            name.into(),
            SharedShape::capsule(
                Vector::new(a.x, a.y, a.z),
                Vector::new(b.x, b.y, b.z),
                radius,
            ),
            Isometry3::identity(),
        ),
    }
}

impl StanceScene {
    /// The table top, the pedestal and the patient solids of `procedure`.
    pub fn new(procedure: &Procedure) -> StanceScene {
        let table = procedure.table;
        let mut solids = vec![
            solid_part("table top", &table.top_solid()),
            solid_part("table base", &table.base),
        ];
        for b in &procedure.patient {
            solids.push(solid_part(&format!("patient {}", b.name), &b.solid));
        }
        StanceScene { table, solids }
    }

    /// The closest scene solid to `body` at `world_from_base` with the table top at
    /// `table_height`, when nearer than `margin` (None: the body clears every solid by `margin`).
    /// Heights outside the table's range give a contact with the table.
    pub fn contact(
        &self,
        body: &StanceBody,
        world_from_base: &Isometry3<f64>,
        table_height: f64,
        margin: f64,
    ) -> Option<Contact> {
        let Ok(world_from_table) = self.table.world_from_table(table_height) else {
            return Some(Contact {
                body_part: String::new(),
                solid: "table top".into(),
                distance: 0.0,
            });
        };
        let table_from_base = world_from_table.inverse() * world_from_base;
        let mut worst: Option<Contact> = None;
        for part in &body.parts {
            for solid in &self.solids {
                let Some(d) = scene_distance(part, &table_from_base, solid, margin) else {
                    continue;
                };
                if d < margin && worst.as_ref().is_none_or(|w| d < w.distance) {
                    worst = Some(Contact {
                        body_part: part.name.clone(),
                        solid: solid.name.clone(),
                        distance: d,
                    });
                }
            }
        }
        worst
    }

    /// The first solid a capsule (segment `a`–`b` in W, `radius`) touches with the table top at
    /// `table_height`, or None when it clears them all (a height outside the table's range touches
    /// the top): an arm or a tool shaft over the patient.
    pub fn capsule_contact(
        &self,
        a: &Vector3<f64>,
        b: &Vector3<f64>,
        radius: f64,
        table_height: f64,
    ) -> Option<&str> {
        let Ok(world_from_table) = self.table.world_from_table(table_height) else {
            return Some("table top");
        };
        let table_from_world = world_from_table.inverse();
        let (a, b) = (
            table_from_world.transform_point(&Point3::from(*a)).coords,
            table_from_world.transform_point(&Point3::from(*b)).coords,
        );
        let capsule = parry3d_f64::shape::Capsule::new(
            Vector::new(a.x, a.y, a.z),
            Vector::new(b.x, b.y, b.z),
            radius,
        );
        let (lo, hi) = (a.inf(&b).add_scalar(-radius), a.sup(&b).add_scalar(radius));
        self.solids
            .iter()
            .find(|solid| {
                let apart = (solid.lo - hi).sup(&(lo - solid.hi));
                apart.max() <= 0.0
                    && parry3d_f64::query::distance(
                        &Pose::identity(),
                        &capsule,
                        &to_pose(&solid.from_shape),
                        solid.shape.as_ref(),
                    )
                    .map_or(true, |d| d.distance <= 0.0)
            })
            .map(|solid| solid.name.as_str())
    }

    /// Whether `body` at `world_from_base` clears every solid by `margin` at `table_height`
    /// (stops at the first part that does not).
    pub fn clear(
        &self,
        body: &StanceBody,
        world_from_base: &Isometry3<f64>,
        table_height: f64,
        margin: f64,
    ) -> bool {
        let Ok(world_from_table) = self.table.world_from_table(table_height) else {
            return false;
        };
        let table_from_base = world_from_table.inverse() * world_from_base;
        let c = (table_from_base * Point3::from(body.centre)).coords;
        self.solids.iter().all(|solid| {
            // The whole body's bounding sphere first: far from the solid, no part can touch it.
            let outside = (solid.lo - c).sup(&(c - solid.hi)).sup(&Vector3::zeros());
            outside.norm() - body.radius >= margin
                || body.parts.iter().all(|part| {
                    scene_distance(part, &table_from_base, solid, margin)
                        .is_none_or(|d| d >= margin)
                })
        })
    }
}
