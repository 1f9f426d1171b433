//! The admissible base region S_B ⊂ ℝ³ × S¹ (reference eq. set_base): base poses b = (x, y, z, ψ) of a
//! humanoid around the table.
//!
//! - (x, y): the robot's floor footprint (`robot.yaml` `footprint`, a rectangle centred on the base,
//!   length along base x, width along base y), turned by the yaw ψ, lies inside the room bounds and at
//!   least `table_clearance` away from the obstacle outline — the floor projection (axis-aligned bounding
//!   rectangle in W) of the tilted table top and the patient solids at the chosen table height.
//! - z: the standing base height minus a crouch in `crouch_range`: z ∈ [h_stand − c_max, h_stand − c_min].
//! - ψ: free.
//!
//! Two humanoids' bases must keep their footprints `robot_spacing` apart ([`bases_clear`]).
//!
//! ```
//! use trocar::robot::Footprint;
//! use trocar::task::{base_region::{bases_clear, BasePose, BaseRegion}, procedure::Procedure};
//! let p = Procedure::load_named("cholecystectomy").unwrap();
//! let fp = Footprint { length: 0.36, width: 0.56, x_offset: 0.0 };
//! let region = BaseRegion::from_procedure(&p, 0.8, fp, [0.79, 0.79]).unwrap();
//! assert!(!region.contains_xy(0.0, 0.0)); // under the table
//! let beside = BasePose { x: 0.2, y: -0.7, z: 0.79, yaw: std::f64::consts::FRAC_PI_2 };
//! assert!(region.admits(&beside));
//! let cells = region.grid(0.1, &[0.0, std::f64::consts::FRAC_PI_2]).unwrap();
//! assert!(cells.iter().all(|c| region.contains_xy(c.x, c.y)));
//! let neighbour = BasePose { x: 0.5, ..beside };
//! assert!(!bases_clear((&fp, &beside), (&fp, &neighbour), 0.1)); // footprints overlap
//! ```

use super::procedure::Procedure;
use super::stance::{bodies_clear, Contact, StanceBody, StanceScene};
use super::TaskError;
use crate::robot::{Footprint, Robot, RobotConfig};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector2};
use std::sync::Arc;

/// An axis-aligned rectangle of the floor (world x, y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect2 {
    pub min: Vector2<f64>,
    pub max: Vector2<f64>,
}

impl Rect2 {
    /// Distance from a point to the rectangle (0 inside).
    pub fn distance(&self, p: &Vector2<f64>) -> f64 {
        let d = (self.min - p).sup(&(p - self.max)).sup(&Vector2::zeros());
        d.norm()
    }

    pub fn contains(&self, p: &Vector2<f64>) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    pub(crate) fn as_oriented(&self) -> OrientedRect {
        OrientedRect {
            centre: (self.min + self.max) / 2.0,
            half: (self.max - self.min) / 2.0,
            yaw: 0.0,
        }
    }
}

/// A rectangle of the floor turned by `yaw` about its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedRect {
    pub centre: Vector2<f64>,
    /// Half length (along the turned x) and half width.
    pub half: Vector2<f64>,
    pub yaw: f64,
}

impl OrientedRect {
    /// Corners, counter-clockwise.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let (s, c) = self.yaw.sin_cos();
        let ex = Vector2::new(c, s) * self.half.x;
        let ey = Vector2::new(-s, c) * self.half.y;
        [
            self.centre - ex - ey,
            self.centre + ex - ey,
            self.centre + ex + ey,
            self.centre - ex + ey,
        ]
    }

    /// Whether two rectangles overlap (separating axis test on the four edge normals).
    pub fn overlaps(&self, other: &OrientedRect) -> bool {
        let (a, b) = (self.corners(), other.corners());
        let axes = [a[1] - a[0], a[3] - a[0], b[1] - b[0], b[3] - b[0]];
        axes.iter().all(|axis| {
            let proj = |pts: &[Vector2<f64>; 4]| {
                pts.iter()
                    .map(|p| p.dot(axis))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                        (lo.min(v), hi.max(v))
                    })
            };
            let ((a0, a1), (b0, b1)) = (proj(&a), proj(&b));
            a0 <= b1 && b0 <= a1
        })
    }
}

/// Floor gap between two rectangles (0 when they touch or overlap).
pub fn rect_gap(a: &OrientedRect, b: &OrientedRect) -> f64 {
    if a.overlaps(b) {
        return 0.0;
    }
    let (ca, cb) = (a.corners(), b.corners());
    let mut best = f64::INFINITY;
    for (pts, poly) in [(&ca, &cb), (&cb, &ca)] {
        for p in pts.as_slice() {
            for i in 0..4 {
                best = best.min(point_segment_distance(p, &poly[i], &poly[(i + 1) % 4]));
            }
        }
    }
    best
}

fn point_segment_distance(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

/// A base pose b = (x, y, z, ψ).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BasePose {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub yaw: f64,
}

impl BasePose {
    /// ᵂT_B(b) = Trans(x, y, z) · Rz(ψ).
    pub fn world_from_base(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.x, self.y, self.z),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw),
        )
    }

    /// The footprint rectangle at this pose.
    pub fn footprint_rect(&self, footprint: &Footprint) -> OrientedRect {
        let (s, c) = self.yaw.sin_cos();
        OrientedRect {
            centre: Vector2::new(self.x, self.y) + Vector2::new(c, s) * footprint.x_offset,
            half: Vector2::new(footprint.length, footprint.width) / 2.0,
            yaw: self.yaw,
        }
    }
}

/// Whether two humanoids' footprints at their bases keep at least `margin` between them.
pub fn bases_clear(a: (&Footprint, &BasePose), b: (&Footprint, &BasePose), margin: f64) -> bool {
    let (ra, rb) = (a.1.footprint_rect(a.0), b.1.footprint_rect(b.0));
    !ra.overlaps(&rb) && rect_gap(&ra, &rb) >= margin
}

/// `[z_min, z_max]` of the base: standing height minus the crouch range.
pub fn base_height_range(robot: &RobotConfig) -> [f64; 2] {
    let h = robot.standing_base_height;
    [h - robot.crouch_range[1], h - robot.crouch_range[0]]
}

/// One grid cell of S_B: its centre and the yaws (indices into the given list) admissible there.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseCell {
    pub x: f64,
    pub y: f64,
    pub yaws: Vec<usize>,
}

/// How S_B keeps a robot's body off the table and patient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StanceRule {
    /// The robot's collision shapes (arms excluded) and a foot block keep `table_clearance` in 3D
    /// from the table top, the pedestal and the patient ([`super::stance`]).
    #[default]
    Body,
    /// The floor footprint keeps `table_clearance` from the floor projection of the top and the
    /// patient (the rule before the 3D test; kept for comparison).
    Footprint,
}

/// The 3D stance test of one robot in one procedure.
#[derive(Debug)]
pub struct Stance {
    pub body: StanceBody,
    pub scene: StanceScene,
}

/// S_B for one robot at one table height.
#[derive(Debug, Clone)]
pub struct BaseRegion {
    /// Floor outline of table + patient (W).
    pub obstacle: Rect2,
    pub room: Rect2,
    pub table_clearance: f64,
    pub footprint: Footprint,
    /// `[z_min, z_max]` of the base.
    pub height_range: [f64; 2],
    /// When set, a base's heading must be within `max_off` (rad) of the direction from the base to
    /// `point` (W): see [`BaseRegion::with_facing`].
    pub facing: Option<Facing>,
    /// The table height the outline and [`BaseRegion::admits`] refer to.
    pub table_height: f64,
    /// The 3D stance test ([`StanceRule::Body`]); None: the footprint rule.
    pub stance: Option<Arc<Stance>>,
}

/// The heading constraint of S_B: face `point` within `max_off` (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facing {
    pub point: Vector2<f64>,
    pub max_off: f64,
}

/// Heights may exceed the range by this much.
const HEIGHT_SLACK: f64 = 1e-9;

impl BaseRegion {
    /// S_B of `procedure` at table height `table_height` for a robot with `footprint` and base heights
    /// `height_range` (see [`base_height_range`]).
    pub fn from_procedure(
        procedure: &Procedure,
        table_height: f64,
        footprint: Footprint,
        height_range: [f64; 2],
    ) -> Result<BaseRegion, TaskError> {
        let world_from_table = procedure.world_from_table(table_height)?;
        let mut corners: Vec<_> = procedure.table.top_solid().aabb_corners().to_vec();
        for b in &procedure.patient {
            corners.extend(b.solid.aabb_corners());
        }
        let (mut lo, mut hi) = (
            Vector2::repeat(f64::INFINITY),
            Vector2::repeat(f64::NEG_INFINITY),
        );
        for c in corners {
            let w = world_from_table * Point3::from(c);
            lo = lo.inf(&w.xy().coords);
            hi = hi.sup(&w.xy().coords);
        }
        let room = &procedure.room;
        let placed = procedure.placed(table_height)?;
        let centroid = placed
            .ports
            .iter()
            .map(|p| p.rcm.xy())
            .sum::<Vector2<f64>>()
            / placed.ports.len().max(1) as f64;
        let mut region = BaseRegion::new(
            Rect2 { min: lo, max: hi },
            Rect2 {
                min: Vector2::new(room.x[0], room.y[0]),
                max: Vector2::new(room.x[1], room.y[1]),
            },
            room.table_clearance,
            footprint,
            height_range,
        )?;
        region.table_height = table_height;
        Ok(region.with_facing(centroid, room.heading_tolerance_deg.to_radians()))
    }

    /// S_B for the robot described by `robot` (its footprint, standing height and crouch range).
    pub fn for_robot(
        procedure: &Procedure,
        table_height: f64,
        robot: &RobotConfig,
    ) -> Result<BaseRegion, TaskError> {
        BaseRegion::from_procedure(
            procedure,
            table_height,
            robot.footprint,
            base_height_range(robot),
        )
    }

    /// Check and assemble.
    pub fn new(
        obstacle: Rect2,
        room: Rect2,
        table_clearance: f64,
        footprint: Footprint,
        height_range: [f64; 2],
    ) -> Result<BaseRegion, TaskError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(finite(obstacle.min.as_slice())
            && finite(obstacle.max.as_slice())
            && finite(room.min.as_slice())
            && finite(room.max.as_slice()))
        {
            return Err(TaskError::param("room", "bounds must be finite"));
        }
        if !(table_clearance.is_finite() && table_clearance >= 0.0) {
            return Err(TaskError::param(
                "table_clearance",
                format!("must be finite and >= 0, got {table_clearance}"),
            ));
        }
        if !(footprint.length.is_finite()
            && footprint.width.is_finite()
            && footprint.x_offset.is_finite()
            && footprint.length > 0.0
            && footprint.width > 0.0)
        {
            return Err(TaskError::param(
                "footprint",
                format!("length and width must be positive, got {footprint:?}"),
            ));
        }
        let [z0, z1] = height_range;
        if !(z0.is_finite() && z1.is_finite() && 0.0 < z0 && z0 <= z1) {
            return Err(TaskError::param(
                "height_range",
                format!("[{z0}, {z1}] must satisfy 0 < lo <= hi"),
            ));
        }
        Ok(BaseRegion {
            obstacle,
            room,
            table_clearance,
            footprint,
            height_range,
            facing: None,
            table_height: f64::NAN,
            stance: None,
        })
    }

    /// Require headings within `max_off` (rad; ≥ π: no constraint) of the direction to `point`.
    pub fn with_facing(mut self, point: Vector2<f64>, max_off: f64) -> BaseRegion {
        self.facing = (max_off < std::f64::consts::PI).then_some(Facing { point, max_off });
        self
    }

    /// Whether heading ψ at (x, y) meets the facing constraint (always, without one; a base on the
    /// point itself faces it).
    pub fn faces(&self, x: f64, y: f64, yaw: f64) -> bool {
        let Some(f) = self.facing else { return true };
        let d = f.point - Vector2::new(x, y);
        if d.norm() < 1e-9 {
            return true;
        }
        let off = (yaw - d.y.atan2(d.x) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        off.abs() <= f.max_off + 1e-9
    }

    /// The same region with the 3D stance test of `robot` ([`StanceRule::Body`]).
    pub fn with_body(mut self, robot: &Robot, procedure: &Procedure) -> BaseRegion {
        self.stance = Some(Arc::new(Stance {
            body: StanceBody::new(robot),
            scene: StanceScene::new(procedure),
        }));
        self
    }

    /// The rule this region applies.
    pub fn rule(&self) -> StanceRule {
        if self.stance.is_some() {
            StanceRule::Body
        } else {
            StanceRule::Footprint
        }
    }

    /// Point test (necessary for every yaw): the base origin is inside the room and, under the
    /// footprint rule, at least `table_clearance` from the obstacle outline.
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        let p = Vector2::new(x, y);
        self.room.contains(&p)
            && (self.stance.is_some() || self.obstacle.distance(&p) >= self.table_clearance)
    }

    /// Planar test of (x, y, ψ): the turned footprint is inside the room, the heading faces the
    /// ports, and the body clears the table and patient (the 3D test at [`Self::table_height`]
    /// with the base at its highest; the footprint rule: the footprint clears the outline).
    pub fn admits_planar(&self, x: f64, y: f64, yaw: f64) -> bool {
        let z = self.height_range[1];
        self.admits_at(&BasePose { x, y, z, yaw }, self.table_height)
    }

    /// Full test of b = (x, y, z, ψ) at [`Self::table_height`].
    pub fn admits(&self, b: &BasePose) -> bool {
        self.admits_at(b, self.table_height)
    }

    /// Full test of b = (x, y, z, ψ) with the table top at `table_height`: z within the base
    /// height range, the footprint inside the room, the heading, and the stance rule.
    pub fn admits_at(&self, b: &BasePose, table_height: f64) -> bool {
        let [z0, z1] = self.height_range;
        if !([b.x, b.y, b.z, b.yaw].iter().all(|v| v.is_finite())
            && b.z >= z0 - HEIGHT_SLACK
            && b.z <= z1 + HEIGHT_SLACK
            && self.faces(b.x, b.y, b.yaw))
        {
            return false;
        }
        let rect = b.footprint_rect(&self.footprint);
        if !rect.corners().iter().all(|c| self.room.contains(c)) {
            return false;
        }
        match &self.stance {
            Some(s) => s.scene.clear(
                &s.body,
                &b.world_from_base(),
                table_height,
                self.table_clearance,
            ),
            None => {
                let obstacle = self.obstacle.as_oriented();
                !rect.overlaps(&obstacle) && rect_gap(&rect, &obstacle) >= self.table_clearance
            }
        }
    }

    /// What the body meets at b with the top at `table_height` (None when clear, or under the
    /// footprint rule).
    pub fn contact(&self, b: &BasePose, table_height: f64) -> Option<Contact> {
        let s = self.stance.as_ref()?;
        s.scene.contact(
            &s.body,
            &b.world_from_base(),
            table_height,
            self.table_clearance,
        )
    }

    /// Whether this robot at `b` and another at `other_b` keep `margin` apart: their bodies when
    /// both regions have the 3D test, else their footprints.
    pub fn clear_of(
        &self,
        b: &BasePose,
        other: &BaseRegion,
        other_b: &BasePose,
        margin: f64,
    ) -> bool {
        match (&self.stance, &other.stance) {
            (Some(s), Some(o)) => bodies_clear(
                &s.body,
                &b.world_from_base(),
                &o.body,
                &other_b.world_from_base(),
                margin,
            ),
            _ => bases_clear((&self.footprint, b), (&other.footprint, other_b), margin),
        }
    }

    /// Cell centres `room.min + (i + ½)·step` that pass [`BaseRegion::contains_xy`] and admit at least
    /// one of `yaws` (all of them are kept when `yaws` is empty), with the admissible yaw indices.
    pub fn grid(&self, step: f64, yaws: &[f64]) -> Result<Vec<BaseCell>, TaskError> {
        if !(step.is_finite() && step > 0.0) {
            return Err(TaskError::param(
                "step",
                format!("grid step must be positive, got {step}"),
            ));
        }
        let size = self.room.max - self.room.min;
        let (nx, ny) = (
            (size.x / step).floor() as usize,
            (size.y / step).floor() as usize,
        );
        let mut out = Vec::new();
        for i in 0..nx {
            for j in 0..ny {
                let x = self.room.min.x + (i as f64 + 0.5) * step;
                let y = self.room.min.y + (j as f64 + 0.5) * step;
                if !self.contains_xy(x, y) {
                    continue;
                }
                let ok: Vec<usize> = (0..yaws.len())
                    .filter(|&k| self.admits_planar(x, y, yaws[k]))
                    .collect();
                if yaws.is_empty() || !ok.is_empty() {
                    out.push(BaseCell { x, y, yaws: ok });
                }
            }
        }
        Ok(out)
    }
}
