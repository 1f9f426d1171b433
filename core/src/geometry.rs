//! Small pose helpers shared by every module: RPY, quaternion parsing (x, y, z, w) and checks.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Rotation `Rz(yaw) * Ry(pitch) * Rx(roll)` (URDF convention).
pub fn rot_rpy(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(roll, pitch, yaw)
}

/// Pose from a translation and URDF roll-pitch-yaw.
pub fn iso_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        rot_rpy(rpy[0], rpy[1], rpy[2]),
    )
}

/// Why a user-supplied pose was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("pose needs 7 numbers x,y,z,qx,qy,qz,qw, got {0}")]
    Arity(usize),
    #[error("pose component {index} is not finite ({value})")]
    NotFinite { index: usize, value: f64 },
    #[error("quaternion norm is {norm:.9}, not 1 within {tol:e}")]
    NotUnit { norm: f64, tol: f64 },
}

/// Quaternions whose norm is within this of 1 are normalized; others are refused.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-6;

/// A pose from `[x, y, z, qx, qy, qz, qw]`: finite, quaternion unit within
/// [`QUATERNION_NORM_TOLERANCE`] (then normalized).
///
/// ```
/// let p = trocar::geometry::pose_from_xyz_quat(&[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]).unwrap();
/// assert_eq!(p.translation.vector.y, 2.0);
/// assert!(trocar::geometry::pose_from_xyz_quat(&[0.0; 7]).is_err());
/// ```
pub fn pose_from_xyz_quat(v: &[f64]) -> Result<Isometry3<f64>, PoseError> {
    if v.len() != 7 {
        return Err(PoseError::Arity(v.len()));
    }
    if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(PoseError::NotFinite { index, value });
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(PoseError::NotUnit {
            norm,
            tol: QUATERNION_NORM_TOLERANCE,
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// `[x, y, z, qx, qy, qz, qw]` of a pose (quaternion with w >= 0).
pub fn xyz_quat(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let mut q = *p.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// Position and rotation-angle distance between two poses (m, rad).
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let da = a.rotation.angle_to(&b.rotation);
    (dp, da)
}

/// The reflection S = diag(1, -1, 1) applied by conjugation: S · T · S⁻¹.
/// Maps a left-arm pose to the mirrored right-arm pose (reference eq. right_from_left_symmetry).
///
/// ```
/// use nalgebra::{Isometry3, Vector3};
/// let t = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.3, -0.2, 0.5));
/// let m = trocar::geometry::mirror_y(&trocar::geometry::mirror_y(&t));
/// assert!((m.to_homogeneous() - t.to_homogeneous()).norm() < 1e-12);
/// ```
pub fn mirror_y(t: &Isometry3<f64>) -> Isometry3<f64> {
    let v = t.translation.vector;
    let q = t.rotation.quaternion();
    // S R S with S = diag(1,-1,1): quaternion (x, y, z, w) -> (-x, y, -z, w).
    Isometry3::from_parts(
        Translation3::new(v.x, -v.y, v.z),
        UnitQuaternion::new_unchecked(Quaternion::new(q.w, -q.i, q.j, -q.k)),
    )
}

/// S·R·S with S = diag(1, −1, 1): the rotation part of [`mirror_y`] on a matrix.
///
/// ```
/// let r = trocar::geometry::rot_rpy(0.3, -0.2, 0.5).to_rotation_matrix().into_inner();
/// let m = trocar::geometry::mirror_rot(&r);
/// let s = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(1.0, -1.0, 1.0));
/// assert!((m - s * r * s).norm() < 1e-15);
/// ```
#[inline]
pub fn mirror_rot(r: &Matrix3<f64>) -> Matrix3<f64> {
    let mut m = *r;
    m[(0, 1)] = -m[(0, 1)];
    m[(1, 0)] = -m[(1, 0)];
    m[(1, 2)] = -m[(1, 2)];
    m[(2, 1)] = -m[(2, 1)];
    m
}

/// Unit x axis of a pose's rotation (the shaft axis for tool frames).
pub fn x_axis(t: &Isometry3<f64>) -> Vector3<f64> {
    t.rotation * Vector3::x()
}
