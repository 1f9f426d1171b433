//! Self-collision of one arm's configuration against the robot's own body (the other arm held at
//! its nominal pose), skipping the allowed-touch pairs of `robot.yaml`.
//!
//! Broad phase: bounding spheres (cheap, rejects most pairs), then bounding capsules (segment
//! distance: tight for the arms' cylinders and elongated boxes, and exact for capsules and
//! spheres), then one separating axis (the line between the capsule axes' closest points, by the
//! shapes' support functions: it separates most near misses of boxes and cylinders); narrow
//! phase: parry3d for the rest.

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
    /// Bounding capsule: segment ends (same frame as `center`) and radius; `exact` when the
    /// capsule is the shape itself (capsules, spheres).
    ends: [Vector3<f64>; 2],
    cap_radius: f64,
    exact: bool,
    /// The shape's support function, where it has a closed form.
    support: Support,
}

/// A shape's support function h(d) = max over its points x of x · d, in its own frame, for the
/// shapes that have a closed form (a separating-axis test before the narrow phase).
#[derive(Clone, Debug)]
enum Support {
    Ball(f64),
    /// Segment ends and radius.
    Capsule(Vector3<f64>, Vector3<f64>, f64),
    /// Half height (along y, parry's axis) and radius.
    Cylinder(f64, f64),
    /// Half extents.
    Cuboid(Vector3<f64>),
    /// A convex polyhedron's vertices (the maximum of x · d over them).
    Convex(std::sync::Arc<[Vector3<f64>]>),
    None,
}

impl Support {
    fn of(shape: &SharedShape) -> Support {
        let v = |p: parry3d_f64::math::Vector| Vector3::new(p.x, p.y, p.z);
        if let Some(b) = shape.as_ball() {
            Support::Ball(b.radius)
        } else if let Some(c) = shape.as_capsule() {
            Support::Capsule(v(c.segment.a), v(c.segment.b), c.radius)
        } else if let Some(c) = shape.as_cylinder() {
            Support::Cylinder(c.half_height, c.radius)
        } else if let Some(c) = shape.as_cuboid() {
            Support::Cuboid(v(c.half_extents))
        } else if let Some(c) = shape.as_convex_polyhedron() {
            Support::Convex(c.points().iter().map(|&p| v(p)).collect())
        } else {
            Support::None
        }
    }

    /// h(d) for a unit `d` in the shape's frame.
    #[inline]
    fn at(&self, d: &Vector3<f64>) -> Option<f64> {
        Some(match *self {
            Support::Ball(r) => r,
            Support::Capsule(a, b, r) => a.dot(d).max(b.dot(d)) + r,
            Support::Cylinder(h, r) => h * d.y.abs() + r * (d.x * d.x + d.z * d.z).max(0.0).sqrt(),
            Support::Cuboid(e) => e.x * d.x.abs() + e.y * d.y.abs() + e.z * d.z.abs(),
            Support::Convex(ref points) => points
                .iter()
                .map(|p| p.dot(d))
                .fold(f64::NEG_INFINITY, f64::max),
            Support::None => return None,
        })
    }
}

/// Margin (m) by which a separating axis must separate: nearer than that, parry decides.
const SEPARATION_SLACK: f64 = 1e-9;

/// One shape of a pair as placed now: its frame and the shape, and its sphere centre (base
/// frame).
#[derive(Clone, Copy)]
struct PairSide<'a>(&'a Frame, &'a Placed, &'a Vector3<f64>);

/// A node of the static shapes' bounding-sphere tree: its sphere, the index after its subtree
/// (where the walk goes when the sphere is missed), and the static shape of a leaf.
#[derive(Clone, Copy, Debug)]
struct SphereNode {
    center: Vector3<f64>,
    radius: f64,
    skip: u32,
    leaf: u32,
}

const INNER: u32 = u32::MAX;

/// Top-down bounding-sphere tree over `items` (static shape indices): split at the median along
/// the axis of widest centre spread.
fn sphere_tree(items: &mut [u32], shapes: &[Placed], out: &mut Vec<SphereNode>) {
    let at = out.len();
    if let [only] = *items {
        let s = &shapes[only as usize];
        out.push(SphereNode {
            center: s.center,
            radius: s.radius,
            skip: at as u32 + 1,
            leaf: only,
        });
        return;
    }
    let mean = items
        .iter()
        .fold(Vector3::zeros(), |a, &i| a + shapes[i as usize].center)
        / items.len() as f64;
    let radius = items
        .iter()
        .map(|&i| (shapes[i as usize].center - mean).norm() + shapes[i as usize].radius)
        .fold(0.0, f64::max)
        + CAPSULE_SLACK;
    out.push(SphereNode {
        center: mean,
        radius,
        skip: 0,
        leaf: INNER,
    });
    let spread = |k: usize| {
        let (lo, hi) = items
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &i| {
                let x = shapes[i as usize].center[k];
                (l.min(x), h.max(x))
            });
        hi - lo
    };
    let axis = (0..3)
        .max_by(|&a, &b| spread(a).total_cmp(&spread(b)))
        .unwrap_or(0);
    items.sort_by(|&a, &b| {
        shapes[a as usize].center[axis]
            .total_cmp(&shapes[b as usize].center[axis])
            .then(a.cmp(&b))
    });
    let (l, r) = items.split_at_mut(items.len() / 2);
    sphere_tree(l, shapes, out);
    sphere_tree(r, shapes, out);
    out[at].skip = out.len() as u32;
}

/// Slack added to bounding-capsule radii against rounding (m).
const CAPSULE_SLACK: f64 = 1e-9;

/// The bounding capsule of `shape` in its own frame: segment ends, radius, and whether it is exact.
fn shape_capsule(
    shape: &SharedShape,
    sphere: (Vector3<f64>, f64),
) -> ([Vector3<f64>; 2], f64, bool) {
    let v = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
    if let Some(b) = shape.as_ball() {
        return ([Vector3::zeros(); 2], b.radius, true);
    }
    if let Some(c) = shape.as_capsule() {
        let (a, b) = (c.segment.a, c.segment.b);
        return ([v(a.x, a.y, a.z), v(b.x, b.y, b.z)], c.radius, true);
    }
    if let Some(c) = shape.as_cylinder() {
        // Every point of the cylinder is within its radius of the axis segment.
        let h = c.half_height;
        return ([v(0.0, -h, 0.0), v(0.0, h, 0.0)], c.radius, false);
    }
    if let Some(c) = shape.as_cuboid() {
        // Along the longest half extent; radius = the cross-section's half diagonal.
        let e = c.half_extents;
        let e = [e.x, e.y, e.z];
        let k = (0..3).max_by(|&i, &j| e[i].total_cmp(&e[j])).unwrap_or(0);
        let mut end = Vector3::zeros();
        end[k] = e[k];
        let r = (0..3)
            .filter(|&i| i != k)
            .map(|i| e[i] * e[i])
            .sum::<f64>()
            .sqrt();
        return ([-end, end], r, false);
    }
    if let Some(c) = shape.as_convex_polyhedron() {
        let points: Vec<Vector3<f64>> = c.points().iter().map(|p| v(p.x, p.y, p.z)).collect();
        return hull_capsule(&points).unwrap_or(([sphere.0; 2], sphere.1, false));
    }
    // Other shapes: the bounding sphere.
    ([sphere.0; 2], sphere.1, false)
}

/// A capsule around `points` (a convex hull's vertices, which bound it): the axis along their
/// principal direction through their centroid, cut to the extent of their projections, and the
/// radius the farthest point's distance to that segment. None for an empty or non-finite set.
fn hull_capsule(points: &[Vector3<f64>]) -> Option<([Vector3<f64>; 2], f64, bool)> {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let cov = points.iter().fold(nalgebra::Matrix3::zeros(), |c, p| {
        c + (p - mean) * (p - mean).transpose()
    });
    let eig = cov.symmetric_eigen();
    let k = eig.eigenvalues.imax();
    let axis = eig.eigenvectors.column(k).into_owned();
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
            let t = (p - mean).dot(&axis);
            (l.min(t), h.max(t))
        });
    let ends = [mean + axis * lo, mean + axis * hi];
    let radius = points
        .iter()
        .map(|p| segment_distance(p, p, &ends[0], &ends[1]))
        .fold(0.0, f64::max);
    (radius.is_finite() && lo.is_finite()).then_some((ends, radius, false))
}

/// Distance between segments [p1, q1] and [p2, q2] (either may be a point): the one
/// segment-distance routine of the crate (capsule tests of the arms and of the tools).
#[inline]
pub(crate) fn segment_distance(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> f64 {
    segment_gap(p1, q1, p2, q2).norm()
}

/// The vector from the closest point of segment [p1, q1] to the closest point of [p2, q2]
/// (Ericson, Real-Time Collision Detection, 5.1.9); its length is the segments' distance.
#[inline]
pub(crate) fn segment_gap(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> Vector3<f64> {
    const EPS: f64 = 1e-24;
    let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let s = if denom > EPS * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let t = (b * s + f) / e;
            if t < 0.0 {
                ((-c / a).clamp(0.0, 1.0), 0.0)
            } else if t > 1.0 {
                (((b - c) / a).clamp(0.0, 1.0), 1.0)
            } else {
                (s, t)
            }
        }
    };
    p2 + d2 * t - (p1 + d1 * s)
}

/// The support function of shape `a` carried by frame `f`, at the unit base-frame direction `d`.
#[inline]
fn support(f: &Frame, a: &Placed, d: &Vector3<f64>) -> Option<f64> {
    // In the frame's coordinates, then the shape's: h(d) = (f ∘ s).p · d + h_s(Rᵀ d).
    let df = f.r.tr_mul(d);
    let ds = a.from_shape.r.tr_mul(&df);
    Some(f.p.dot(d) + a.from_shape.p.dot(&df) + a.support.at(&ds)?)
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
    by_level_mm: Vec<(u32, u32)>,
    /// The squared bounding-sphere radius sums of `pairs_mm` and `by_level_mm`, pair by pair.
    pairs_mm_r2: Vec<f64>,
    by_level_mm_r2: Vec<f64>,
    moving_start: Vec<usize>,
    mm_start: Vec<usize>,
    /// Bounding-sphere tree over the static shapes (depth-first, with skip links), and which
    /// static shapes each moving shape is checked against (`moving × statics`, row-major).
    static_tree: Vec<SphereNode>,
    ms_checked: Vec<bool>,
    pub link_names: Vec<String>,
}

/// Per-thread buffers of [`SelfCollision::check`].
#[derive(Debug, Clone, Default)]
pub struct CollisionScratch {
    /// Bounding-sphere centres of the moving shapes in the base frame (the capsule ends are
    /// placed only for the few pairs whose spheres meet).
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
            let shape_from_sphere = s.link_from_shape.inverse() * s.bound_center;
            let (ends, cap_radius, exact) =
                shape_capsule(&s.shape, (shape_from_sphere.coords, s.bound_radius));
            let from = Frame::from_iso(&from_shape);
            Placed {
                link: s.link,
                shape: s.shape.clone(),
                from_shape: from,
                center: c.coords,
                radius: s.bound_radius,
                ends: ends.map(|e| from.p + from.r * e),
                cap_radius: cap_radius + CAPSULE_SLACK,
                exact,
                support: Support::of(&s.shape),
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
        let mut ms_checked = vec![false; moving.len() * statics.len()];
        for &(a, b) in &pairs_ms {
            ms_checked[a as usize * statics.len() + b as usize] = true;
        }
        let mut static_tree = Vec::new();
        let mut items: Vec<u32> = (0..statics.len() as u32).collect();
        if !items.is_empty() {
            sphere_tree(&mut items, &statics, &mut static_tree);
        }
        let (by_level_mm, mm_start) =
            group(&pairs_mm, &|p| seg[p.0 as usize].max(seg[p.1 as usize]));
        let r2 = |pairs: &[(u32, u32)]| -> Vec<f64> {
            pairs
                .iter()
                .map(|&(a, b)| {
                    let r = moving[a as usize].radius + moving[b as usize].radius;
                    r * r
                })
                .collect()
        };
        let (pairs_mm_r2, by_level_mm_r2) = (r2(&pairs_mm), r2(&by_level_mm));
        SelfCollision {
            side,
            seg,
            moving,
            statics,
            pairs_ms,
            pairs_mm,
            pairs_mm_r2,
            by_level_mm_r2,
            by_level_moving,
            by_level_mm,
            moving_start,
            mm_start,
            static_tree,
            ms_checked,
            link_names: tree.link_names.clone(),
        }
    }

    /// Number of (moving, static) and (moving, moving) pairs checked.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.pairs_ms.len(), self.pairs_mm.len())
    }

    /// Moving shape `a` as placed by `fk` (its centre current in `cs`).
    #[inline]
    fn moving_side<'a>(
        &'a self,
        fk: &'a ArmScratch,
        cs: &'a CollisionScratch,
        a: u32,
    ) -> PairSide<'a> {
        let a = a as usize;
        PairSide(&fk.frames[self.seg[a]], &self.moving[a], &cs.centers[a])
    }

    /// Static shape `b` (base frame).
    #[inline]
    fn static_side(&self, b: u32) -> PairSide<'_> {
        let s = &self.statics[b as usize];
        PairSide(&Frame::IDENTITY, s, &s.center)
    }

    /// The first static shape (in tree order) that moving shape `a` collides with: the walk skips
    /// every subtree whose sphere misses `a`'s, so most of the body costs one test.
    #[inline]
    fn against_statics(&self, fk: &ArmScratch, cs: &CollisionScratch, a: u32) -> Option<u32> {
        let ma = self.moving_side(fk, cs, a);
        let (c, r) = (ma.2, ma.1.radius);
        let row = &self.ms_checked[a as usize * self.statics.len()..][..self.statics.len()];
        let mut i = 0;
        while let Some(n) = self.static_tree.get(i) {
            let rr = r + n.radius;
            if (c - n.center).norm_squared() > rr * rr {
                i = n.skip as usize;
                continue;
            }
            if n.leaf != INNER && row[n.leaf as usize] {
                let b = self.static_side(n.leaf);
                if self.pair(ma.0, ma.1, b.0, b.1) {
                    return Some(n.leaf);
                }
            }
            i += 1;
        }
        None
    }

    /// Sphere test, then the capsule test and parry ([`Self::pair`]), or parry alone without
    /// `capsules` (the reference the capsule test must match; the checks themselves do the
    /// sphere test in `moving_pair_hit` and the static tree's walk).
    #[cfg(test)]
    fn hit(&self, a: PairSide, b: PairSide, capsules: bool) -> bool {
        let r = a.1.radius + b.1.radius;
        if (a.2 - b.2).norm_squared() > r * r {
            return false;
        }
        if capsules {
            self.pair(a.0, a.1, b.0, b.1)
        } else {
            self.narrow(a.0, a.1, b.0, b.1)
        }
    }

    /// Capsule test (the ends placed by the shapes' frames `fa`, `fb`), then (unless both
    /// capsules are exact) the separating axis, then parry.
    #[inline]
    fn pair(&self, fa: &Frame, a: &Placed, fb: &Frame, b: &Placed) -> bool {
        let (ea, eb) = (
            a.ends.map(|e| fa.p + fa.r * e),
            b.ends.map(|e| fb.p + fb.r * e),
        );
        let r = a.cap_radius + b.cap_radius;
        let gap = segment_gap(&ea[0], &ea[1], &eb[0], &eb[1]);
        let d2 = gap.norm_squared();
        if d2 > r * r {
            return false;
        }
        if a.exact && b.exact {
            return true;
        }
        // Separating axis: the line between the capsule axes' closest points. Most pairs whose
        // capsules overlap are near misses of boxes and cylinders, which it separates.
        if d2 > 1e-18 {
            let d = gap / d2.sqrt();
            if let (Some(ha), Some(hb)) = (support(fa, a, &d), support(fb, b, &-d)) {
                if ha + hb < -SEPARATION_SLACK {
                    return false;
                }
            }
        }
        self.narrow(fa, a, fb, b)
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
            let mv = &self.moving[m as usize];
            cs.centers[m as usize] = f.p + f.r * mv.center;
            if self.against_statics(fk, cs, m).is_some() {
                return true;
            }
        }
        let span = self.mm_start[level]..self.mm_start[level + 1];
        self.moving_pair_hit(
            fk,
            cs,
            &self.by_level_mm[span.clone()],
            &self.by_level_mm_r2[span],
        )
        .is_some()
    }

    /// A colliding (link, link) pair, None when the configuration is collision-free: the first
    /// found (moving shapes in order against the static body, then moving against moving).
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
        for a in 0..self.moving.len() as u32 {
            if let Some(b) = self.against_statics(fk, cs, a) {
                let (m, s) = (&self.moving[a as usize], &self.statics[b as usize]);
                return Some((m.link, s.link));
            }
        }
        let (a, b) = self.moving_pair_hit(fk, cs, &self.pairs_mm, &self.pairs_mm_r2)?;
        let (ma, mb) = (&self.moving[a as usize], &self.moving[b as usize]);
        Some((ma.link, mb.link))
    }

    /// The first of the (moving, moving) `pairs` that collides: the sphere test on the centres
    /// and the pairs' squared radius sums `r2`, then [`Self::pair`].
    #[inline]
    fn moving_pair_hit(
        &self,
        fk: &ArmScratch,
        cs: &CollisionScratch,
        pairs: &[(u32, u32)],
        r2: &[f64],
    ) -> Option<(u32, u32)> {
        let c = &cs.centers[..self.moving.len()];
        for (&(a, b), &r2) in pairs.iter().zip(r2) {
            if (c[a as usize] - c[b as usize]).norm_squared() > r2 {
                continue;
            }
            let (sa, sb) = (self.moving_side(fk, cs, a), self.moving_side(fk, cs, b));
            if self.pair(sa.0, sa.1, sb.0, sb.1) {
                return Some((a, b));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::fk_all;
    use crate::robot::resolve_robot;
    use rand::{Rng, SeedableRng};

    #[test]
    fn segment_distance_matches_brute_force() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let mut v = || {
            Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
        };
        for i in 0..2000 {
            let (p1, mut q1, p2, q2) = (v(), v(), v(), v());
            if i % 10 == 0 {
                q1 = p1; // degenerate segment
            }
            let exact = segment_gap(&p1, &q1, &p2, &q2).norm_squared();
            let mut best = f64::INFINITY;
            let n = 200;
            for a in 0..=n {
                let x = p1 + (q1 - p1) * (a as f64 / n as f64);
                for b in 0..=n {
                    let y = p2 + (q2 - p2) * (b as f64 / n as f64);
                    best = best.min((x - y).norm_squared());
                }
            }
            assert!(exact <= best + 1e-12, "{i}: {exact} > brute {best}");
            assert!(
                best.sqrt() - exact.sqrt() < 0.02,
                "{i}: {exact} vs brute {best}"
            );
        }
    }

    /// Every colliding (link, link) pair by the sphere test + parry alone over all pairs.
    fn all_colliding(
        coll: &SelfCollision,
        fk: &ArmScratch,
        cs: &CollisionScratch,
    ) -> Vec<(usize, usize)> {
        let ms = coll
            .pairs_ms
            .iter()
            .filter(|&&(a, b)| coll.hit(coll.moving_side(fk, cs, a), coll.static_side(b), false))
            .map(|&(a, b)| (coll.moving[a as usize].link, coll.statics[b as usize].link));
        let mm = coll
            .pairs_mm
            .iter()
            .filter(|&&(a, b)| {
                coll.hit(
                    coll.moving_side(fk, cs, a),
                    coll.moving_side(fk, cs, b),
                    false,
                )
            })
            .map(|&(a, b)| (coll.moving[a as usize].link, coll.moving[b as usize].link));
        ms.chain(mm).collect()
    }

    /// The closed-form support functions equal parry's support points' projections, for random
    /// directions and each shape kind (a missing term would make the separating axis lie).
    #[test]
    fn support_functions_match_parry() {
        use parry3d_f64::shape::SupportMap;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(9);
        let shapes = [
            SharedShape::cylinder(0.2, 0.05),
            SharedShape::cylinder(0.03, 0.1),
            SharedShape::cuboid(0.3, 0.02, 0.05),
            SharedShape::ball(0.07),
            SharedShape::capsule(
                Vector::new(0.1, -0.2, 0.0),
                Vector::new(0.0, 0.1, 0.3),
                0.04,
            ),
            SharedShape::convex_hull(
                &(0..40)
                    .map(|_| {
                        let d = crate::capmap::validate::random_unit(&mut rng);
                        Vector::new(0.1 * d.x, 0.03 * d.y + 0.02, 0.2 * d.z)
                    })
                    .collect::<Vec<_>>(),
            )
            .unwrap(),
        ];
        for shape in &shapes {
            let sup = Support::of(shape);
            let sm: &dyn SupportMap = if let Some(c) = shape.as_cylinder() {
                c
            } else if let Some(c) = shape.as_cuboid() {
                c
            } else if let Some(c) = shape.as_ball() {
                c
            } else if let Some(c) = shape.as_convex_polyhedron() {
                c
            } else {
                shape.as_capsule().unwrap()
            };
            for _ in 0..1000 {
                let d = crate::capmap::validate::random_unit(&mut rng);
                let p = sm.local_support_point(Vector::new(d.x, d.y, d.z));
                let want = Vector3::new(p.x, p.y, p.z).dot(&d);
                let got = sup.at(&d).unwrap();
                assert!(
                    (got - want).abs() < 1e-12,
                    "{sup:?} at {d:?}: {got} vs {want}"
                );
            }
        }
        assert!(matches!(
            Support::of(&SharedShape::compound(vec![(
                Pose::identity(),
                SharedShape::ball(0.1)
            )])),
            Support::None
        ));
    }

    /// The sphere tree, the capsule test and the separating axis only skip pairs parry would
    /// find apart: the same verdict as the sphere test + parry alone over every pair, the pair
    /// reported is one of the colliding ones, and the level-wise check agrees, on random
    /// configurations of every arm.
    #[test]
    fn capsule_broad_phase_agrees_with_parry() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(6);
        for name in ["g1", "h1", "h1_2"] {
            let robot = Robot::load(&resolve_robot(name).unwrap()).unwrap();
            for side in [Side::Left, Side::Right] {
                let arm = robot.arm(side);
                let coll = SelfCollision::new(&robot, side);
                let mut s = ArmScratch::new(arm);
                let mut cs = CollisionScratch::default();
                let mut hits = 0;
                for _ in 0..5000 {
                    let q: Vec<f64> = (0..arm.dof())
                        .map(|j| rng.random_range(arm.lower[j]..=arm.upper[j]))
                        .collect();
                    fk_all(arm, &mut s, &q);
                    let fast = coll.first_collision(&s, &mut cs);
                    let reference = all_colliding(&coll, &s, &cs);
                    assert_eq!(
                        fast.is_some(),
                        !reference.is_empty(),
                        "{name} {side} q={q:?}"
                    );
                    if let Some(p) = fast {
                        assert!(
                            reference.contains(&p),
                            "{name} {side}: {p:?} is not a colliding pair, q={q:?}"
                        );
                    }
                    let mut levels = CollisionScratch::default();
                    let by_level = (0..arm.dof()).any(|l| coll.check_level(&s, &mut levels, l));
                    assert_eq!(by_level, fast.is_some(), "{name} {side} q={q:?}");
                    hits += fast.is_some() as usize;
                }
                assert!(
                    hits > 100,
                    "{name} {side}: only {hits} collisions: a weak test"
                );
            }
        }
    }
}
