//! The operating table and the patient lying on it, as simple solids for clearance.
//!
//! Table frame `T`: origin at the centre of the table top surface, x towards the patient's head, y towards
//! the patient's right, z up out of the top (the axes of `W` when the table is level).
//! ᵂT_T(h) = Trans(0, 0, h) · Ry(tilt): the top's centre is `h` above the floor origin and the top
//! pitches about its lateral axis through that centre. **tilt > 0 is Trendelenburg (head down)**,
//! tilt < 0 reverse Trendelenburg (head up): Ry(tilt) maps the head direction +x to (cos, 0, −sin).
//!
//! ```
//! use trocar::task::table::{Solid, Table, TableTop};
//! let top = TableTop { length: 2.0, width: 0.5, thickness: 0.1 };
//! let table = Table { top, height_range: [0.6, 1.0], default_height: 0.8, tilt: 0.3, base: Table::default_base(&top, 0.8) };
//! assert!(!table.base.contains(&[0.0, 0.0, -0.05].into())); // the pedestal starts below the top
//! let w = table.world_from_table(0.8).unwrap();
//! let head = w * nalgebra::Point3::new(1.0, 0.0, 0.0);
//! assert!(head.z < 0.8); // Trendelenburg: head down
//! assert!(table.world_from_table(1.2).is_err());
//! let torso = Solid::Capsule { a: [0.0, 0.0, 0.1].into(), b: [0.5, 0.0, 0.1].into(), radius: 0.15 };
//! assert!((torso.signed_distance(&[0.2, 0.0, 0.3].into()) - 0.05).abs() < 1e-12);
//! ```

use super::TaskError;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// Table top dimensions (m): length along x, width along y, thickness below the surface.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableTop {
    pub length: f64,
    pub width: f64,
    pub thickness: f64,
}

/// An adjustable, tiltable operating table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    pub top: TableTop,
    /// Allowed heights of the top surface centre above the floor (m).
    pub height_range: [f64; 2],
    pub default_height: f64,
    /// rad; > 0 Trendelenburg (head down), < 0 reverse Trendelenburg.
    pub tilt: f64,
    /// The pedestal and its floor plate: a box of `T` below the top (moves with the top).
    pub base: Solid,
}

/// Size of the default pedestal (m, along `T` x and y): a column on its floor plate, centred under
/// the top, narrower than the top so that feet fit under the overhang.
pub const DEFAULT_BASE_SIZE: [f64; 2] = [0.60, 0.30];

/// Heights may exceed the range by this much (rounding of searched values).
const HEIGHT_SLACK: f64 = 1e-9;

impl Table {
    /// ᵂT_T for a table height `h` (within [`Table::height_range`]).
    pub fn world_from_table(&self, h: f64) -> Result<Isometry3<f64>, TaskError> {
        let [lo, hi] = self.height_range;
        if !(h.is_finite() && h >= lo - HEIGHT_SLACK && h <= hi + HEIGHT_SLACK) {
            return Err(TaskError::param(
                "height",
                format!("{h} m is outside the table's height range [{lo}, {hi}] m"),
            ));
        }
        Ok(Isometry3::from_parts(
            Translation3::new(0.0, 0.0, h),
            UnitQuaternion::from_euler_angles(0.0, self.tilt, 0.0),
        ))
    }

    /// The table top as a box solid in `T`.
    pub(crate) fn top_solid(&self) -> Solid {
        Solid::Box {
            centre: Vector3::new(0.0, 0.0, -self.top.thickness / 2.0),
            half_extents: Vector3::new(self.top.length, self.top.width, self.top.thickness) / 2.0,
        }
    }

    /// The default pedestal of a top: [`DEFAULT_BASE_SIZE`], from the top's underside down to the
    /// floor at the default height.
    pub fn default_base(top: &TableTop, default_height: f64) -> Solid {
        let depth = (default_height - top.thickness).max(0.0);
        Solid::Box {
            centre: Vector3::new(0.0, 0.0, -top.thickness - depth / 2.0),
            half_extents: Vector3::new(DEFAULT_BASE_SIZE[0], DEFAULT_BASE_SIZE[1], depth) / 2.0,
        }
    }

    /// Whether a point of `T` is inside the table top.
    pub fn top_contains(&self, p: &Vector3<f64>) -> bool {
        self.top_solid().contains(p)
    }
}

/// A simple solid in the table frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// Axis-aligned (in `T`) box.
    Box {
        centre: Vector3<f64>,
        half_extents: Vector3<f64>,
    },
    /// Segment `a`–`b` swept by a sphere (a sphere when `a == b`).
    Capsule {
        a: Vector3<f64>,
        b: Vector3<f64>,
        radius: f64,
    },
}

impl Solid {
    /// Signed distance from the surface: negative inside.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Solid::Box {
                centre,
                half_extents,
            } => {
                let q = (p - centre).abs() - half_extents;
                let outside = q.map(|v| v.max(0.0)).norm();
                outside + q.max().min(0.0)
            }
            Solid::Capsule { a, b, radius } => {
                let ab = b - a;
                let len2 = ab.norm_squared();
                let t = if len2 > 0.0 {
                    ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (p - (a + ab * t)).norm() - radius
            }
        }
    }

    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        self.signed_distance(p) < 0.0
    }

    /// Corners of an axis-aligned bounding box in `T`.
    pub(crate) fn aabb_corners(&self) -> [Vector3<f64>; 8] {
        let (lo, hi) = match self {
            Solid::Box {
                centre,
                half_extents,
            } => (centre - half_extents, centre + half_extents),
            Solid::Capsule { a, b, radius } => {
                let r = Vector3::repeat(*radius);
                (a.inf(b) - r, a.sup(b) + r)
            }
        };
        std::array::from_fn(|i| {
            Vector3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
    }

    /// Lowest point (z in `W`) of the bounding box when `T` is placed by `world_from_table`.
    pub(crate) fn lowest_z(&self, world_from_table: &Isometry3<f64>) -> f64 {
        self.aabb_corners()
            .iter()
            .map(|c| (world_from_table * Point3::from(*c)).z)
            .fold(f64::INFINITY, f64::min)
    }
}

/// A named part of the patient body model.
#[derive(Debug, Clone, PartialEq)]
pub struct BodySolid {
    pub name: String,
    pub solid: Solid,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_signed_distance() {
        let b = Solid::Box {
            centre: Vector3::zeros(),
            half_extents: Vector3::new(1.0, 0.5, 0.25),
        };
        assert!((b.signed_distance(&Vector3::new(2.0, 0.0, 0.0)) - 1.0).abs() < 1e-15);
        assert!((b.signed_distance(&Vector3::new(0.0, 0.0, 0.0)) + 0.25).abs() < 1e-15);
        assert!((b.signed_distance(&Vector3::new(2.0, 1.5, 0.0)) - 2f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn tilt_sign_convention() {
        let top = TableTop {
            length: 2.0,
            width: 0.5,
            thickness: 0.1,
        };
        let t = Table {
            top,
            height_range: [0.6, 1.0],
            default_height: 0.8,
            tilt: -0.2,
            base: Table::default_base(&top, 0.8),
        };
        let head = t.world_from_table(0.7).unwrap() * Point3::new(1.0, 0.0, 0.0);
        assert!(
            (head.z - (0.7 + 0.2f64.sin())).abs() < 1e-12,
            "reverse Trendelenburg raises the head"
        );
        assert!(t.world_from_table(f64::NAN).is_err());
    }
}
