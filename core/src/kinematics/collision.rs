//! Self-collision of one arm's configuration against the robot's own body (the other arm held at
//! its nominal pose), skipping the allowed-touch pairs of `robot.yaml`.
//!
//! Broad phase: bounding spheres (cheap, rejects most pairs), first of each moving link (all its
//! shapes) against a sphere tree over the static shapes and against the other moving links, then
//! of its shapes; then bounding capsules (segment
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
#[derive(Clone, Copy, Debug)]
enum Support {
    Ball(f64),
    /// Segment ends and radius.
    Capsule(Vector3<f64>, Vector3<f64>, f64),
    /// Half height (along y, parry's axis) and radius.
    Cylinder(f64, f64),
    /// Half extents.
    Cuboid(Vector3<f64>),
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
            Support::None => return None,
        })
    }
}

/// Margin (m) by which a separating axis must separate: nearer than that, parry decides.
const SEPARATION_SLACK: f64 = 1e-9;

/// One shape of a pair as placed now: its frame and the shape, and its sphere centre (base
/// frame).
#[cfg(test)]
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
    // Other shapes (convex hulls of meshes): the bounding sphere.
    ([sphere.0; 2], sphere.1, false)
}

/// The vector from the closest point of segment [p1, q1] to the closest point of [p2, q2]
/// (Ericson, Real-Time Collision Detection, 5.1.9); its length is the segments' distance.
#[inline]
fn segment_gap(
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

/// The shapes of one moving link: their range in `moving`, and a sphere around their bounding
/// spheres (segment frame).
#[derive(Clone, Debug)]
struct Group {
    shapes: std::ops::Range<u32>,
    center: Vector3<f64>,
    radius: f64,
}

impl Group {
    fn around(shapes: std::ops::Range<u32>, moving: &[Placed]) -> Group {
        let of = &moving[shapes.start as usize..shapes.end as usize];
        let (lo, hi) = of.iter().fold(
            (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), m| {
                let r = Vector3::repeat(m.radius);
                (lo.inf(&(m.center - r)), hi.sup(&(m.center + r)))
            },
        );
        let center = (lo + hi) / 2.0;
        let radius = of
            .iter()
            .map(|m| (m.center - center).norm() + m.radius)
            .fold(0.0, f64::max)
            + CAPSULE_SLACK;
        Group {
            shapes,
            center,
            radius,
        }
    }
}

/// Precomputed collision model of one arm (immutable; share it).
#[derive(Clone)]
pub struct SelfCollision {
    pub side: Side,
    /// Segment index of each moving shape.
    seg: Vec<usize>,
    moving: Vec<Placed>,
    statics: Vec<Placed>,
    /// Every checked (moving, static) and (moving, moving) shape pair (the reference of the tests).
    pairs_ms: Vec<(u32, u32)>,
    pairs_mm: Vec<(u32, u32)>,
    /// The moving links, in segment order.
    groups: Vec<Group>,
    /// Checked (moving link, moving link) pairs grouped by the higher segment, with their squared
    /// sphere radius sums; `*_start[l]..*_start[l + 1]` is level `l` (as for `groups`).
    group_pairs: Vec<(u32, u32)>,
    group_pairs_r2: Vec<f64>,
    groups_start: Vec<usize>,
    pairs_start: Vec<usize>,
    /// Bounding-sphere tree over the static shapes (depth-first, with skip links), and which
    /// static shapes each moving link is checked against (`groups × statics`, row-major).
    static_tree: Vec<SphereNode>,
    gs_checked: Vec<bool>,
    pub link_names: Vec<String>,
}

/// Per-thread buffers of [`SelfCollision::check`].
#[derive(Debug, Clone, Default)]
pub struct CollisionScratch {
    /// Bounding-sphere centres (base frame) of the moving links, and of their shapes where
    /// `placed` says so: a link's shapes are placed only when its sphere meets another (the
    /// capsule ends only for the few pairs whose spheres meet).
    group_centers: Vec<Vector3<f64>>,
    placed: Vec<bool>,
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
        // Moving links (the shapes of a link are consecutive, as `robot.shapes` lists them), in
        // segment order (stable), so that each level's links are consecutive.
        let mut ranges: Vec<std::ops::Range<u32>> = Vec::new();
        for a in 0..moving.len() as u32 {
            match ranges.last_mut() {
                Some(r) if moving[r.start as usize].link == moving[a as usize].link => {
                    r.end = a + 1
                }
                _ => ranges.push(a..a + 1),
            }
        }
        let mut groups: Vec<Group> = ranges
            .into_iter()
            .map(|r| Group::around(r, &moving))
            .collect();
        groups.sort_by_key(|g| seg[g.shapes.start as usize]);
        let group_seg: Vec<usize> = groups
            .iter()
            .map(|g| seg[g.shapes.start as usize])
            .collect();
        let link_of = |g: &Group| moving[g.shapes.start as usize].link;
        let levels = arm.dof();
        let mut groups_start = vec![0];
        for l in 0..levels {
            let end = groups_start[l]
                + group_seg[groups_start[l]..]
                    .iter()
                    .take_while(|&&k| k == l)
                    .count();
            groups_start.push(end);
        }
        let mut group_pairs = Vec::new();
        let mut pairs_start = vec![0];
        for l in 0..levels {
            for b in groups_start[l]..groups_start[l + 1] {
                for a in 0..b {
                    let (ga, gb) = (&groups[a], &groups[b]);
                    if group_seg[a] != group_seg[b] && !robot.allowed_pair(link_of(ga), link_of(gb))
                    {
                        group_pairs.push((a as u32, b as u32));
                    }
                }
            }
            pairs_start.push(group_pairs.len());
        }
        let group_pairs_r2 = group_pairs
            .iter()
            .map(|&(a, b)| {
                let r = groups[a as usize].radius + groups[b as usize].radius;
                r * r
            })
            .collect();
        let mut gs_checked = vec![false; groups.len() * statics.len()];
        for (g, group) in groups.iter().enumerate() {
            for (b, st) in statics.iter().enumerate() {
                gs_checked[g * statics.len() + b] = !robot.allowed_pair(link_of(group), st.link);
            }
        }
        let mut static_tree = Vec::new();
        let mut items: Vec<u32> = (0..statics.len() as u32).collect();
        if !items.is_empty() {
            sphere_tree(&mut items, &statics, &mut static_tree);
        }
        SelfCollision {
            side,
            seg,
            moving,
            statics,
            pairs_ms,
            pairs_mm,
            groups,
            group_pairs,
            group_pairs_r2,
            groups_start,
            pairs_start,
            static_tree,
            gs_checked,
            link_names: tree.link_names.clone(),
        }
    }

    /// Number of (moving, static) and (moving, moving) pairs checked.
    pub fn pair_counts(&self) -> (usize, usize) {
        (self.pairs_ms.len(), self.pairs_mm.len())
    }

    /// Moving shape `a` as placed by `fk` (its centre current in `cs`).
    #[cfg(test)]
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
    #[cfg(test)]
    fn static_side(&self, b: u32) -> PairSide<'_> {
        let s = &self.statics[b as usize];
        PairSide(&Frame::IDENTITY, s, &s.center)
    }

    /// The frame of moving link `g`'s segment.
    #[inline]
    fn group_frame<'a>(&self, fk: &'a ArmScratch, g: usize) -> &'a Frame {
        &fk.frames[self.seg[self.groups[g].shapes.start as usize]]
    }

    /// Place the shapes' sphere centres of moving link `g` (base frame), once per placement of
    /// its segment.
    #[inline]
    fn place(&self, fk: &ArmScratch, cs: &mut CollisionScratch, g: usize) {
        if cs.placed[g] {
            return;
        }
        cs.placed[g] = true;
        let f = self.group_frame(fk, g);
        let r = &self.groups[g].shapes;
        for m in r.start as usize..r.end as usize {
            cs.centers[m] = f.p + f.r * self.moving[m].center;
        }
    }

    /// Place moving link `g`'s sphere (its shapes later, on demand).
    #[inline]
    fn place_group(&self, fk: &ArmScratch, cs: &mut CollisionScratch, g: usize) {
        let f = self.group_frame(fk, g);
        cs.group_centers[g] = f.p + f.r * self.groups[g].center;
        cs.placed[g] = false;
    }

    fn fit_scratch(&self, cs: &mut CollisionScratch) {
        if cs.centers.len() != self.moving.len() || cs.placed.len() != self.groups.len() {
            cs.centers.resize(self.moving.len(), Vector3::zeros());
            cs.group_centers.resize(self.groups.len(), Vector3::zeros());
            cs.placed.resize(self.groups.len(), false);
        }
    }

    /// The first (moving shape, static shape) pair of moving link `g` that collides, static
    /// shapes in tree order: the walk skips every subtree whose sphere misses the link's, so most
    /// of the body costs one test; at a static shape the link's spheres meet, its shapes are
    /// tested one by one.
    #[inline]
    fn against_statics(
        &self,
        fk: &ArmScratch,
        cs: &mut CollisionScratch,
        g: usize,
    ) -> Option<(u32, u32)> {
        let (c, r) = (cs.group_centers[g], self.groups[g].radius);
        let n = self.statics.len();
        let row = &self.gs_checked[g * n..][..n];
        let shapes = self.groups[g].shapes.clone();
        let f = self.group_frame(fk, g);
        let mut i = 0;
        while let Some(node) = self.static_tree.get(i) {
            let rr = r + node.radius;
            if (c - node.center).norm_squared() > rr * rr {
                i = node.skip as usize;
                continue;
            }
            if node.leaf != INNER && row[node.leaf as usize] {
                self.place(fk, cs, g);
                let b = &self.statics[node.leaf as usize];
                for a in shapes.clone() {
                    let ma = &self.moving[a as usize];
                    let rr = ma.radius + b.radius;
                    if (cs.centers[a as usize] - b.center).norm_squared() <= rr * rr
                        && self.pair(f, ma, &Frame::IDENTITY, b)
                    {
                        return Some((a, node.leaf));
                    }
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
        self.fit_scratch(cs);
        let links = self.groups_start[level]..self.groups_start[level + 1];
        for g in links.clone() {
            self.place_group(fk, cs, g);
        }
        for g in links {
            if self.against_statics(fk, cs, g).is_some() {
                return true;
            }
        }
        let span = self.pairs_start[level]..self.pairs_start[level + 1];
        self.moving_pair_hit(fk, cs, span).is_some()
    }

    /// A colliding (link, link) pair, None when the configuration is collision-free: the first
    /// found (moving links in order against the static body, then moving against moving).
    pub fn first_collision(
        &self,
        fk: &ArmScratch,
        cs: &mut CollisionScratch,
    ) -> Option<(usize, usize)> {
        self.fit_scratch(cs);
        for g in 0..self.groups.len() {
            self.place_group(fk, cs, g);
        }
        for g in 0..self.groups.len() {
            if let Some((a, b)) = self.against_statics(fk, cs, g) {
                let (m, s) = (&self.moving[a as usize], &self.statics[b as usize]);
                return Some((m.link, s.link));
            }
        }
        let (a, b) = self.moving_pair_hit(fk, cs, 0..self.group_pairs.len())?;
        let (ma, mb) = (&self.moving[a as usize], &self.moving[b as usize]);
        Some((ma.link, mb.link))
    }

    /// The first colliding (moving shape, moving shape) pair of the moving-link pairs `span` of
    /// `group_pairs`: the links' sphere test, then their shapes' sphere tests and
    /// [`Self::pair`].
    #[inline]
    fn moving_pair_hit(
        &self,
        fk: &ArmScratch,
        cs: &mut CollisionScratch,
        span: std::ops::Range<usize>,
    ) -> Option<(u32, u32)> {
        for (&(ga, gb), &r2) in self.group_pairs[span.clone()]
            .iter()
            .zip(&self.group_pairs_r2[span])
        {
            let (ga, gb) = (ga as usize, gb as usize);
            if (cs.group_centers[ga] - cs.group_centers[gb]).norm_squared() > r2 {
                continue;
            }
            self.place(fk, cs, ga);
            self.place(fk, cs, gb);
            let (fa, fb) = (self.group_frame(fk, ga), self.group_frame(fk, gb));
            for a in self.groups[ga].shapes.clone() {
                let ma = &self.moving[a as usize];
                for b in self.groups[gb].shapes.clone() {
                    let mb = &self.moving[b as usize];
                    let r = ma.radius + mb.radius;
                    if (cs.centers[a as usize] - cs.centers[b as usize]).norm_squared() <= r * r
                        && self.pair(fa, ma, fb, mb)
                    {
                        return Some((a, b));
                    }
                }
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
        ];
        for shape in &shapes {
            let sup = Support::of(shape);
            let sm: &dyn SupportMap = if let Some(c) = shape.as_cylinder() {
                c
            } else if let Some(c) = shape.as_cuboid() {
                c
            } else if let Some(c) = shape.as_ball() {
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
            Support::of(
                &SharedShape::convex_hull(&[
                    Vector::new(0.0, 0.0, 0.0),
                    Vector::new(1.0, 0.0, 0.0),
                    Vector::new(0.0, 1.0, 0.0),
                    Vector::new(0.0, 0.0, 1.0),
                ])
                .unwrap()
            ),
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
                    for g in 0..coll.groups.len() {
                        coll.place(&s, &mut cs, g);
                    }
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
