//! An arm as a serial chain of actuated joints, with fixed and locked joints folded in.

use super::trig::LANES;
use crate::robot::urdf::{JointKind, TreeJoint, UrdfTree};
use crate::robot::{RobotConfig, RobotError, Side};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A rigid transform as rotation matrix + translation (faster to compose than quaternions in FK).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub r: Matrix3<f64>,
    pub p: Vector3<f64>,
}

impl Frame {
    pub const IDENTITY: Frame = Frame {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        p: Vector3::new(0.0, 0.0, 0.0),
    };

    pub(crate) fn from_iso(t: &Isometry3<f64>) -> Frame {
        Frame {
            r: *t.rotation.to_rotation_matrix().matrix(),
            p: t.translation.vector,
        }
    }

    pub fn to_iso(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.p),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r)),
        )
    }

    /// The mirror image S·F·S⁻¹ (S = diag(1, −1, 1)): a pose of one arm as the other arm's.
    #[inline]
    pub fn mirrored(&self) -> Frame {
        Frame {
            r: crate::geometry::mirror_rot(&self.r),
            p: Vector3::new(self.p.x, -self.p.y, self.p.z),
        }
    }

    #[inline(always)]
    pub(crate) fn mul(&self, o: &Frame) -> Frame {
        Frame {
            r: self.r * o.r,
            p: self.p + self.r * o.p,
        }
    }
}

/// The motion axis of a joint, specialised when it is a coordinate axis (the usual case).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Axis {
    X,
    Y,
    Z,
    General(Vector3<f64>),
}

impl Axis {
    fn classify(a: &Vector3<f64>) -> (Axis, f64) {
        // A negative coordinate axis is the positive axis with the joint value negated.
        for (i, ax) in [Axis::X, Axis::Y, Axis::Z].into_iter().enumerate() {
            let mut e = Vector3::zeros();
            e[i] = 1.0;
            if (a - e).norm() < 1e-12 {
                return (ax, 1.0);
            }
            if (a + e).norm() < 1e-12 {
                return (ax, -1.0);
            }
        }
        (Axis::General(*a), 1.0)
    }

    pub(crate) fn vector(&self) -> Vector3<f64> {
        match self {
            Axis::X => Vector3::x(),
            Axis::Y => Vector3::y(),
            Axis::Z => Vector3::z(),
            Axis::General(v) => *v,
        }
    }
}

/// One actuated joint: the fixed transform from the previous moving frame to this joint's frame,
/// then the joint motion about/along `axis` scaled by `sign`.
///
/// A revolute joint turns by θ = `sign`·q + `offset` about `axis`: an origin rotation about the
/// joint's own coordinate axis (the shoulder-roll joints of all three Unitree arms) is folded into
/// `offset`, so FK composes one rotation instead of two.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Segment {
    pub origin: Frame,
    /// Whether `origin.r` is exactly the identity (FK then skips a 3×3 product).
    pub rot_identity: bool,
    pub axis: Axis,
    pub sign: f64,
    /// Folded origin rotation about `axis` (rad) and its (sin, cos).
    pub offset: f64,
    pub offset_sc: (f64, f64),
    pub prismatic: bool,
}

impl Segment {
    fn new(mut origin: Frame, axis: Axis, sign: f64, prismatic: bool) -> Segment {
        let mut offset = 0.0;
        if !prismatic {
            if let Some(a) = origin_angle_about(&origin.r, &axis) {
                offset = a;
                origin.r = Matrix3::identity();
            }
        }
        Segment {
            rot_identity: origin.r == Matrix3::identity(),
            origin,
            axis,
            sign,
            offset,
            offset_sc: offset.sin_cos(),
            prismatic,
        }
    }

    /// (sin θ, cos θ) from (sin q, cos q), for samplers that precompute the joint value's trig.
    #[inline(always)]
    pub(crate) fn angle_sc(&self, s: f64, c: f64) -> (f64, f64) {
        let s = s * self.sign;
        if self.offset == 0.0 {
            return (s, c);
        }
        let (sa, ca) = self.offset_sc;
        (s * ca + c * sa, c * ca - s * sa)
    }
}

/// The angle `a` with `r` = rotation by `a` about the coordinate axis `axis`, if `r` is one
/// (within 1e-12 per entry); `None` for a general axis or a rotation about another axis.
fn origin_angle_about(r: &Matrix3<f64>, axis: &Axis) -> Option<f64> {
    let (i, j, k) = match axis {
        Axis::X => (0, 1, 2),
        Axis::Y => (1, 2, 0),
        Axis::Z => (2, 0, 1),
        Axis::General(_) => return None,
    };
    if *r == Matrix3::identity() {
        return None;
    }
    // Rotation about e_i: columns j, k turn in the (j, k) plane.
    let a = r[(k, j)].atan2(r[(j, j)]);
    let (s, c) = a.sin_cos();
    let mut expect = Matrix3::zeros();
    expect[(i, i)] = 1.0;
    expect[(j, j)] = c;
    expect[(k, k)] = c;
    expect[(k, j)] = s;
    expect[(j, k)] = -s;
    ((r - expect).amax() < 1e-12).then_some(a)
}

/// Immutable serial arm chain from the robot base frame to the end-effector frame.
#[derive(Debug, Clone)]
pub struct ArmChain {
    pub side: Side,
    pub base_frame: String,
    pub tip_link: String,
    pub ee_frame: String,
    pub joint_names: Vec<String>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub nominal: Vec<f64>,
    /// tip link -> E.
    pub ee_offset: Isometry3<f64>,
    /// Link index (in the URDF tree) of each actuated joint's child link.
    pub joint_child_links: Vec<usize>,
    pub(crate) segs: Vec<Segment>,
    /// `sign` and `offset` of the first [`LANES`] segments, zero-padded: the turning angles of a
    /// whole configuration in one vector operation (θ = sign·q + offset).
    pub(crate) angle_sign: [f64; LANES],
    pub(crate) angle_offset: [f64; LANES],
    /// Last actuated joint frame -> E.
    pub(crate) last_to_ee: Frame,
}

impl ArmChain {
    /// Build the chain of `side` from the checked URDF tree and `robot.yaml`.
    pub fn new(tree: &UrdfTree, cfg: &RobotConfig, side: Side) -> Result<ArmChain, RobotError> {
        let arm = cfg.arm(side);
        let base = tree.link(&cfg.base_frame)?;
        let tip = tree.link(&arm.tip_link)?;
        let path = tree.path(base, tip)?;
        let mut want = Vec::new();
        for name in &arm.joints {
            let ji = *tree
                .joint_index
                .get(name)
                .ok_or_else(|| RobotError::UnknownJoint(name.clone()))?;
            if !path.contains(&ji) {
                return Err(RobotError::JointNotOnChain {
                    arm: side,
                    joint: name.clone(),
                    base: cfg.base_frame.clone(),
                    tip: arm.tip_link.clone(),
                });
            }
            if tree.joints[ji].kind == JointKind::Fixed {
                return Err(RobotError::BadJoint {
                    joint: name.clone(),
                    message: format!("is fixed but listed as an actuated joint of the {side} arm"),
                });
            }
            want.push(ji);
        }
        let pos_in_path: Vec<usize> = want
            .iter()
            .map(|j| path.iter().position(|p| p == j).unwrap())
            .collect();
        if pos_in_path.windows(2).any(|w| w[0] >= w[1]) {
            return Err(RobotError::Config {
                path: cfg.urdf.clone(),
                message: format!("arms.{side}.joints are not in chain order from the base"),
            });
        }
        let locked = |j: &TreeJoint| cfg.locked_joints.get(&j.name).copied().unwrap_or(0.0);
        let mut segs = Vec::new();
        let mut acc = Isometry3::identity();
        for &ji in &path {
            let j = &tree.joints[ji];
            if want.contains(&ji) {
                let (axis, sign) = Axis::classify(&j.axis.into_inner());
                let origin = Frame::from_iso(&(acc * j.parent_from_joint));
                segs.push(Segment::new(
                    origin,
                    axis,
                    sign,
                    j.kind == JointKind::Prismatic,
                ));
                acc = Isometry3::identity();
            } else {
                acc = acc * j.parent_from_joint * j.motion(locked(j));
            }
        }
        let ee_offset = arm.ee_offset.iso();
        let mut angle_sign = [0.0; LANES];
        let mut angle_offset = [0.0; LANES];
        for (i, seg) in segs.iter().take(LANES).enumerate() {
            angle_sign[i] = seg.sign;
            angle_offset[i] = seg.offset;
        }
        Ok(ArmChain {
            side,
            base_frame: cfg.base_frame.clone(),
            tip_link: arm.tip_link.clone(),
            ee_frame: arm.ee_frame.clone(),
            joint_names: arm.joints.clone(),
            lower: want.iter().map(|&j| tree.joints[j].lower).collect(),
            upper: want.iter().map(|&j| tree.joints[j].upper).collect(),
            nominal: arm.nominal.clone(),
            ee_offset,
            joint_child_links: want.iter().map(|&j| tree.joints[j].child).collect(),
            segs,
            angle_sign,
            angle_offset,
            last_to_ee: Frame::from_iso(&(acc * ee_offset)),
        })
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.segs.len()
    }

    /// A configuration drawn uniformly within the joint limits.
    pub fn random_configuration(&self, rng: &mut impl rand::Rng) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(&lo, &hi)| rng.random_range(lo..=hi))
            .collect()
    }

    /// Whether `q` is within the joint limits (with a tolerance).
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        q.iter()
            .zip(self.lower.iter().zip(&self.upper))
            .all(|(v, (lo, hi))| *v >= lo - tol && *v <= hi + tol)
    }

    /// Unit axis of actuated joint `i` in its own frame (sign folded in).
    pub fn axis(&self, i: usize) -> Vector3<f64> {
        self.segs[i].axis.vector() * self.segs[i].sign
    }

    /// Distance from the first joint's origin to the EE at any configuration is at most this (m):
    /// the fixed offsets from joint to joint and to the EE, plus each prismatic joint's longest
    /// travel within its limits.
    pub fn reach_bound(&self) -> f64 {
        let mut r = self.last_to_ee.p.norm();
        for s in self.segs.iter().skip(1) {
            r += s.origin.p.norm();
        }
        for (i, s) in self.segs.iter().enumerate() {
            if s.prismatic {
                r += self.lower[i].abs().max(self.upper[i].abs());
            }
        }
        r
    }

    /// Origin of the first actuated joint in the base frame (the shoulder).
    pub fn shoulder(&self) -> Vector3<f64> {
        self.segs[0].origin.p
    }
}
