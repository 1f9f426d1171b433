//! Checked conversions between geometry messages and nalgebra. Incoming poses are validated (finite
//! numbers, a quaternion of norm ≈ 1, normalised) so a NaN never reaches an algorithm.

use nalgebra::{Isometry3, Quaternion as NQuat, Translation3, UnitQuaternion, Vector3};
use trocar_msgs::geometry_msgs::{Point, Pose, Quaternion, Transform, Vector3 as MVector3};

/// Quaternions whose norm is farther than this from 1 are refused (rather than silently normalised).
pub const QUAT_NORM_TOLERANCE: f64 = 1e-2;

/// Why a pose was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("position has a non-finite component ({0}, {1}, {2})")]
    Position(f64, f64, f64),
    #[error("orientation has a non-finite component")]
    NonFiniteQuaternion,
    #[error("orientation is not a unit quaternion (norm {0:.4}; x, y, z, w = 0, 0, 0, 1 is the identity)")]
    NotUnit(f64),
}

pub fn vector_from_point(p: &Point) -> Result<Vector3<f64>, PoseError> {
    if p.x.is_finite() && p.y.is_finite() && p.z.is_finite() {
        Ok(Vector3::new(p.x, p.y, p.z))
    } else {
        Err(PoseError::Position(p.x, p.y, p.z))
    }
}

pub fn quat_from_msg(q: &Quaternion) -> Result<UnitQuaternion<f64>, PoseError> {
    if ![q.x, q.y, q.z, q.w].iter().all(|v| v.is_finite()) {
        return Err(PoseError::NonFiniteQuaternion);
    }
    let raw = NQuat::new(q.w, q.x, q.y, q.z);
    let n = raw.norm();
    if (n - 1.0).abs() > QUAT_NORM_TOLERANCE {
        return Err(PoseError::NotUnit(n));
    }
    Ok(UnitQuaternion::from_quaternion(raw))
}

/// A checked pose as an isometry.
pub fn iso_from_pose(p: &Pose) -> Result<Isometry3<f64>, PoseError> {
    let t = vector_from_point(&p.position)?;
    let r = quat_from_msg(&p.orientation)?;
    Ok(Isometry3::from_parts(Translation3::from(t), r))
}

pub fn point_from_vector(v: &Vector3<f64>) -> Point {
    Point::new(v.x, v.y, v.z)
}

pub fn quat_to_msg(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion::new(q.i, q.j, q.k, q.w)
}

pub fn pose_from_iso(t: &Isometry3<f64>) -> Pose {
    Pose {
        position: point_from_vector(&t.translation.vector),
        orientation: quat_to_msg(&t.rotation),
    }
}

pub fn transform_from_iso(t: &Isometry3<f64>) -> Transform {
    let v = t.translation.vector;
    Transform {
        translation: MVector3::new(v.x, v.y, v.z),
        rotation: quat_to_msg(&t.rotation),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let t = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
        );
        let back = iso_from_pose(&pose_from_iso(&t)).unwrap();
        assert!((back.translation.vector - t.translation.vector).norm() < 1e-15);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-12);
        let mut p = pose_from_iso(&t);
        p.position.y = f64::NAN;
        assert!(matches!(iso_from_pose(&p), Err(PoseError::Position(..))));
        let mut p = pose_from_iso(&t);
        p.orientation = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        assert!(matches!(iso_from_pose(&p), Err(PoseError::NotUnit(_))));
        p.orientation = Quaternion::new(0.0, f64::INFINITY, 0.0, 1.0);
        assert_eq!(iso_from_pose(&p), Err(PoseError::NonFiniteQuaternion));
        // Slightly off-unit quaternions (float text round trips) are normalised.
        p.orientation = Quaternion::new(0.0, 0.0, 0.0, 1.001);
        assert!(iso_from_pose(&p).is_ok());
    }
}
