//! Self-collision of one arm's configuration against the robot's own body (the other arm held at
//! its nominal pose), skipping the allowed-touch pairs of `robot.yaml`.
//!
//! Broad phase: bounding spheres (cheap, rejects almost every pair); narrow phase: parry3d.

use super::chain::Frame;
use super::fk::ArmScratch;
use crate::robot::{CollisionShape, Robot, Side};
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::shape::SharedShape;

#[derive(Clone)]
struct Placed {
    link: usize,
    shape: SharedShape,
    /// Moving: segment frame -> shape. Static: base -> shape.
    from_shape: Frame,
    center: Vector3<f64>,
    radius: f64,
}

/// Precomputed collision model of one arm (immutable; share it).
#[derive(Clone)]
pub struct SelfCollision {
    pub side: Side,
    /// Segment index of each moving shape.
    seg: Vec<usize>,
    moving: Vec<Placed>,
    statics: Vec<Placed>,
    pairs_ms: Vec<(u32, u32)>,
    pairs_mm: Vec<(u32, u32)>,
    /// For [`Self::check_level`]: moving shapes, (moving, static) and (moving, moving) pairs grouped
    /// by the highest segment they depend on; `*_start[l]..*_start[l + 1]` is level `l`.
    by_level_moving: Vec<u32>,
    by_level_ms: Vec<(u32, u32)>,
    by_level_mm: Vec<(u32, u32)>,
    moving_start: Vec<usize>,
    ms_start: Vec<usize>,
    mm_start: Vec<usize>,
    pub link_names: Vec<String>,
}

/// Per-thread buffers of [`SelfCollision::check`].
#[derive(Debug, Clone, Default)]
pub struct CollisionScratch {
    centers: Vec<Vector3<f64>>,
}

fn to_pose(f: &Frame) -> Pose {
    let iso = f.to_iso();
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(f.p.x, f.p.y, f.p.z),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

impl SelfCollision {
    /// Build the model for `side`, with the other arm at its nominal configuration.
    pub fn new(robot: &Robot, side: Side) -> SelfCollision {
        let tree = &robot.tree;
        let arm = robot.arm(side);
        let other = robot.arm(side.other());
        // Which actuated joint (segment) carries each link, and the segment->link transform.
        let mut carrier: Vec<Option<(usize, Isometry3<f64>)>> = vec![None; tree.link_names.len()];
        for (l, slot) in carrier.iter_mut().enumerate() {
            let mut link = l;
            let mut below = Isometry3::identity();
            while let Some(j) = tree.parent_joint[link] {
                let joint = &tree.joints[j];
                if let Some(k) = arm.joint_names.iter().position(|n| *n == joint.name) {
                    *slot = Some((k, below));
                    break;
                }
                below =
                    joint.parent_from_joint * joint.motion(robot.locked_value(&joint.name)) * below;
                link = joint.parent;
            }
        }
        let poses = tree.link_poses(robot.base_link, |j| {
            if let Some(k) = other.joint_names.iter().position(|n| *n == j.name) {
                other.nominal[k]
            } else {
                robot.locked_value(&j.name)
            }
        });
        let mut seg = Vec::new();
        let mut moving = Vec::new();
        let mut statics = Vec::new();
        let place = |s: &CollisionShape, frame_from_link: &Isometry3<f64>| {
            let from_shape = frame_from_link * s.link_from_shape;
            let c: Point3<f64> = frame_from_link * s.bound_center;
            Placed {
                link: s.link,
                shape: s.shape.clone(),
                from_shape: Frame::from_iso(&from_shape),
                center: c.coords,
                radius: s.bound_radius,
            }
        };
        for s in &robot.shapes {
            if let Some((k, seg_from_link)) = &carrier[s.link] {
                seg.push(*k);
                moving.push(place(s, seg_from_link));
            } else if let Some(base_from_link) = &poses[s.link] {
                statics.push(place(s, base_from_link));
            }
        }
        let mut pairs_ms = Vec::new();
        for (a, m) in moving.iter().enumerate() {
            for (b, st) in statics.iter().enumerate() {
                if !robot.allowed_pair(m.link, st.link) {
                    pairs_ms.push((a as u32, b as u32));
                }
            }
        }
        let mut pairs_mm = Vec::new();
        for a in 0..moving.len() {
            for b in a + 1..moving.len() {
                if seg[a] != seg[b] && !robot.allowed_pair(moving[a].link, moving[b].link) {
                    pairs_mm.push((a as u32, b as u32));
                }
            }
        }
        // Group by level (stable, so each level keeps the order of `check`).
        let levels = arm.dof();
        let group = |items: &[(u32, u32)], level: &dyn Fn(&(u32, u32)) -> usize| {
            let mut out: Vec<(u32, u32)> = Vec::with_capacity(items.len());
            let mut start = vec![0];
            for l in 0..levels {
                out.extend(items.iter().filter(|p| level(p) == l));
                start.push(out.len());
            }
            (out, start)
        };
        let singles: Vec<(u32, u32)> = (0..moving.len() as u32).map(|m| (m, 0)).collect();
        let (by_level_moving, moving_start) = group(&singles, &|p| seg[p.0 as usize]);
        let by_level_moving = by_level_moving.into_iter().map(|p| p.0).collect();
        let (by_level_ms, ms_start) = group(&pairs_ms, &|p| seg[p.0 as usize]);
        let (by_level_mm, mm_start) =
            group(&pairs_mm, &|p| seg[p.0 as usize].max(seg[p.1 as usize]));
        SelfCollision {
            side,
            seg,
            moving,
            statics,
            pairs_ms,
            pairs_mm,
            by_level_moving,
            by_level_ms,
            by_level_mm,
            moving_start,
            ms_start,
            mm_start,
            link_names: tree.link_names.clone(),
        }
    }

    /// Number of (moving, static) and (moving, moving) pairs checked.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.pairs_ms.len(), self.pairs_mm.len())
    }

    fn narrow(&self, fa: &Frame, a: &Placed, fb: &Frame, b: &Placed) -> bool {
        let pa = to_pose(&fa.mul(&a.from_shape));
        let pb = to_pose(&fb.mul(&b.from_shape));
        parry3d_f64::query::intersection_test(&pa, a.shape.as_ref(), &pb, b.shape.as_ref())
            .map(|r| r.intersecting)
            .unwrap_or(true)
    }

    /// Whether the arm configuration whose FK filled `fk` collides; the first colliding link
    /// pair is returned by [`Self::first_collision`].
    pub fn check(&self, fk: &ArmScratch, cs: &mut CollisionScratch) -> bool {
        self.first_collision(fk, cs).is_some()
    }

    /// Level-wise check for depth-first samplers: whether any checked pair whose highest moving
    /// segment is `level` collides, given `fk.frames[..=level]` are current and this was called for
    /// every lower level at the same frames (their shape centres are kept in `cs`). A collision at
    /// level `l` holds for every value of the joints above `l`, so their subtree can be skipped.
    /// Calling it for levels `0..dof` checks exactly the pairs of [`Self::check`].
    pub fn check_level(&self, fk: &ArmScratch, cs: &mut CollisionScratch, level: usize) -> bool {
        if cs.centers.len() != self.moving.len() {
            cs.centers.resize(self.moving.len(), Vector3::zeros());
        }
        let f = &fk.frames[level];
        for &m in &self.by_level_moving[self.moving_start[level]..self.moving_start[level + 1]] {
            cs.centers[m as usize] = f.p + f.r * self.moving[m as usize].center;
        }
        for &(a, b) in &self.by_level_ms[self.ms_start[level]..self.ms_start[level + 1]] {
            let (m, s) = (&self.moving[a as usize], &self.statics[b as usize]);
            let r = m.radius + s.radius;
            if (cs.centers[a as usize] - s.center).norm_squared() <= r * r
                && self.narrow(f, m, &Frame::IDENTITY, s)
            {
                return true;
            }
        }
        for &(a, b) in &self.by_level_mm[self.mm_start[level]..self.mm_start[level + 1]] {
            let (ma, mb) = (&self.moving[a as usize], &self.moving[b as usize]);
            let r = ma.radius + mb.radius;
            if (cs.centers[a as usize] - cs.centers[b as usize]).norm_squared() <= r * r
                && self.narrow(
                    &fk.frames[self.seg[a as usize]],
                    ma,
                    &fk.frames[self.seg[b as usize]],
                    mb,
                )
            {
                return true;
            }
        }
        false
    }

    /// The first colliding (link, link) pair, by link index.
    pub fn first_collision(
        &self,
        fk: &ArmScratch,
        cs: &mut CollisionScratch,
    ) -> Option<(usize, usize)> {
        cs.centers.clear();
        for (m, &k) in self.moving.iter().zip(&self.seg) {
            let f = &fk.frames[k];
            cs.centers.push(f.p + f.r * m.center);
        }
        for &(a, b) in &self.pairs_ms {
            let (m, s) = (&self.moving[a as usize], &self.statics[b as usize]);
            let r = m.radius + s.radius;
            if (cs.centers[a as usize] - s.center).norm_squared() > r * r {
                continue;
            }
            if self.narrow(&fk.frames[self.seg[a as usize]], m, &Frame::IDENTITY, s) {
                return Some((m.link, s.link));
            }
        }
        for &(a, b) in &self.pairs_mm {
            let (ma, mb) = (&self.moving[a as usize], &self.moving[b as usize]);
            let r = ma.radius + mb.radius;
            if (cs.centers[a as usize] - cs.centers[b as usize]).norm_squared() > r * r {
                continue;
            }
            if self.narrow(
                &fk.frames[self.seg[a as usize]],
                ma,
                &fk.frames[self.seg[b as usize]],
                mb,
            ) {
                return Some((ma.link, mb.link));
            }
        }
        None
    }
}
