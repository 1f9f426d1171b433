//! The immutable robot model: configuration, checked URDF tree, arm chains and collision shapes.

use super::limits::{
    bound_text, check_angles, check_lengths, joint_bound, read_bounded, read_text_bounded, within,
    MAX_CONFIG_BYTES, MAX_LENGTH, MAX_MESH_BYTES, MAX_MESH_SCALE, MAX_URDF_BYTES,
};
use super::urdf::UrdfTree;
use super::{RobotConfig, RobotError, Side};
use crate::geometry::iso_xyz_rpy;
use crate::kinematics::{fk_all, ArmChain, ArmScratch, Frame};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Environment variable naming the directory that holds `robots/<name>/robot.yaml`.
pub const ROBOTS_DIR_ENV: &str = "TROCAR_ROBOTS_DIR";

/// How far (m, and Frobenius norm of the rotation difference) the mirror image of one arm's pose may
/// lie from the other arm's for [`Robot::mirror_signs`] to call the arms mirror images: real
/// models are symmetric only to their published digits (G1's shoulders sit 0.10022 m and
/// −0.10021 m from the torso's plane: 10 µm), far below a capability map's bins.
pub const MIRROR_TOLERANCE: f64 = 1e-4;

/// One collision primitive of a link, in the link frame.
#[derive(Clone)]
pub struct CollisionShape {
    pub link: usize,
    pub shape: SharedShape,
    pub link_from_shape: Isometry3<f64>,
    /// Bounding sphere in the link frame (broad phase).
    pub bound_center: Point3<f64>,
    pub bound_radius: f64,
}

impl std::fmt::Debug for CollisionShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionShape")
            .field("link", &self.link)
            .field("shape", &self.shape.shape_type())
            .field("bound_radius", &self.bound_radius)
            .finish()
    }
}

/// An immutable humanoid model. `Send + Sync`; share it with `Arc`.
#[derive(Debug)]
pub struct Robot {
    pub config: RobotConfig,
    pub tree: UrdfTree,
    pub base_link: usize,
    /// SHA-256 (hex) of what a capability map depends on: the URDF text, its collision meshes and the kinematic part of
    /// robot.yaml (base frame, locked joints, arms with their end effectors and nominal poses, allowed
    /// collision pairs). Comments, footprint, heights and the tool mount do not change it, so editing
    /// them keeps the cached maps valid.
    pub model_hash: String,
    pub shapes: Vec<CollisionShape>,
    /// Mesh files referenced by collision elements that were not found (their links lose that geometry).
    pub missing_meshes: Vec<String>,
    arms: [Arc<ArmChain>; 2],
}

impl Robot {
    /// Load `robot.yaml` (and the URDF it names, and collision meshes found next to it).
    pub fn load(yaml_path: &Path) -> Result<Robot, RobotError> {
        let yaml = read_text_bounded(yaml_path, MAX_CONFIG_BYTES)?;
        let config = RobotConfig::from_yaml(&yaml, yaml_path)?;
        let dir = yaml_path.parent().unwrap_or(Path::new("."));
        let urdf_path = dir.join(&config.urdf);
        let urdf = read_text_bounded(&urdf_path, MAX_URDF_BYTES)?;
        let urdf_dir = urdf_path.parent().unwrap_or(Path::new(".")).to_path_buf();
        Robot::from_parts(config, &urdf, &|uri| resolve_mesh(&urdf_dir, uri))
    }

    /// Build from texts; `mesh` resolves a collision mesh URI to a file path (None: not available).
    pub fn from_parts(
        config: RobotConfig,
        urdf_text: &str,
        mesh: &dyn Fn(&str) -> Option<PathBuf>,
    ) -> Result<Robot, RobotError> {
        let tree = UrdfTree::from_xml(urdf_text)?;
        let base_link = tree.link(&config.base_frame)?;
        for j in config.locked_joints.keys() {
            if !tree.joint_index.contains_key(j) {
                return Err(RobotError::UnknownJoint(j.clone()));
            }
        }
        for pair in &config.allowed_collisions {
            for l in pair {
                tree.link(l)?;
            }
        }
        check_joint_values(&tree, &config, base_link)?;
        let mut meshes = Sha256::new();
        let (shapes, missing_meshes) = collision_shapes(&tree, mesh, &mut meshes)?;
        let model_hash = kinematic_hash(&config, urdf_text, &format!("{:x}", meshes.finalize()));
        let left = ArmChain::new(&tree, &config, Side::Left)?;
        let right = ArmChain::new(&tree, &config, Side::Right)?;
        Ok(Robot {
            config,
            tree,
            base_link,
            model_hash,
            shapes,
            missing_meshes,
            arms: [Arc::new(left), Arc::new(right)],
        })
    }

    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// Refuse joint values of `side`'s arm that are not finite or past the physical bound of their
    /// joint's kind ([`MAX_ANGLE`](super::limits::MAX_ANGLE) rad, [`MAX_LENGTH`] m), naming the joint. Values outside the
    /// joint limits but within the bounds pass (see [`ArmChain::within_limits`]).
    pub fn check_arm_values(&self, side: Side, q: &[f64]) -> Result<(), RobotError> {
        let arm = self.arm(side);
        for (name, v) in arm.joint_names.iter().zip(q) {
            joint_value(&self.tree, side, name, *v)?;
        }
        Ok(())
    }

    pub fn arm(&self, side: Side) -> &Arc<ArmChain> {
        &self.arms[side.index()]
    }

    /// Joint signs s with FK_other(s ⊙ q) = S · FK_from(q) · S (S = diag(1, −1, 1)) for the arm
    /// mirrored from `from`, found joint by joint and verified at spread configurations, within
    /// [`MIRROR_TOLERANCE`]; None when the arms are not mirror images.
    ///
    /// ```
    /// # use trocar::robot::{Robot, resolve_robot, Side};
    /// # let Ok(path) = resolve_robot("g1") else { return };
    /// let robot = Robot::load(&path).unwrap();
    /// let s = robot.mirror_signs(Side::Left).unwrap();
    /// assert_eq!(s.len(), robot.arm(Side::Left).dof());
    /// assert!(s.iter().all(|&v| v == 1.0 || v == -1.0) && s.contains(&-1.0));
    /// ```
    pub fn mirror_signs(&self, from: Side) -> Option<Vec<f64>> {
        let a = self.arm(from);
        let b = self.arm(from.other());
        if a.dof() != b.dof() {
            return None;
        }
        let n = a.dof();
        let (mut sa, mut sb) = (ArmScratch::new(a), ArmScratch::new(b));
        let close = |fa: &Frame, fb: &Frame| {
            let m = fa.mirrored();
            (m.p - fb.p).norm() < MIRROR_TOLERANCE && (m.r - fb.r).norm() < MIRROR_TOLERANCE
        };
        let mut signs = vec![1.0; n];
        for i in 0..n {
            let mut q = vec![0.0; n];
            q[i] = 0.37f64.clamp(a.lower[i], a.upper[i]);
            if q[i] == 0.0 {
                q[i] = -0.37f64.clamp(a.lower[i], a.upper[i]);
            }
            let fa = fk_all(a, &mut sa, &q);
            let ok = [1.0, -1.0].into_iter().find(|s| {
                let qb: Vec<f64> = q.iter().map(|v| v * s).collect();
                let fb = fk_all(b, &mut sb, &qb);
                close(&fa, &fb)
            })?;
            signs[i] = ok;
        }
        // Verify at a few configurations inside the limits.
        for k in 0..5 {
            let q: Vec<f64> = (0..n)
                .map(|i| {
                    let t = ((k * 7 + i * 3) % 11) as f64 / 10.0;
                    a.lower[i] + (a.upper[i] - a.lower[i]) * (0.1 + 0.8 * t)
                })
                .collect();
            let fa = fk_all(a, &mut sa, &q);
            let qb: Vec<f64> = q.iter().zip(&signs).map(|(v, s)| v * s).collect();
            let fb = fk_all(b, &mut sb, &qb);
            if !close(&fa, &fb) {
                return None;
            }
        }
        Some(signs)
    }

    /// Value of a non-arm joint (locked) or 0.
    pub fn locked_value(&self, joint: &str) -> f64 {
        self.config.locked_joints.get(joint).copied().unwrap_or(0.0)
    }

    /// Whether two links may touch (listed in `allowed_collisions`, or the same link).
    pub(crate) fn allowed_pair(&self, a: usize, b: usize) -> bool {
        if a == b {
            return true;
        }
        let (na, nb) = (&self.tree.link_names[a], &self.tree.link_names[b]);
        self.config
            .allowed_collisions
            .iter()
            .any(|[x, y]| (x == na && y == nb) || (x == nb && y == na))
    }
}

/// `Err` naming the joint unless `v` is within its kind's physical bound.
fn joint_value(tree: &UrdfTree, arm: Side, joint: &str, v: f64) -> Result<(), RobotError> {
    let kind = tree
        .joint_index
        .get(joint)
        .map(|&j| tree.joints[j].kind)
        .ok_or_else(|| RobotError::UnknownJoint(joint.to_string()))?;
    let (max, unit) = joint_bound(kind);
    if within(v, max) {
        return Ok(());
    }
    Err(RobotError::JointValue {
        arm,
        joint: joint.to_string(),
        value: v,
        bound: bound_text(max, unit),
    })
}

/// The arms' tip links reached from the base frame, their nominal values and the locked values
/// within their joints' physical bounds.
fn check_joint_values(
    tree: &UrdfTree,
    config: &RobotConfig,
    base: usize,
) -> Result<(), RobotError> {
    for side in Side::BOTH {
        let arm = config.arm(side);
        let not_reached = || RobotError::TipNotReached {
            arm: side,
            tip: arm.tip_link.clone(),
            base: config.base_frame.clone(),
        };
        let tip = tree.link(&arm.tip_link).map_err(|_| not_reached())?;
        tree.path(base, tip).map_err(|_| not_reached())?;
        for (name, v) in arm.joints.iter().zip(&arm.nominal) {
            joint_value(tree, side, name, *v)?;
        }
    }
    for (name, v) in &config.locked_joints {
        let (max, unit) = joint_bound(tree.joints[tree.joint_index[name]].kind);
        if !within(*v, max) {
            return Err(RobotError::BadJoint {
                joint: name.clone(),
                message: format!(
                    "locked value {v:?} is not a number within {}",
                    bound_text(max, unit)
                ),
            });
        }
    }
    Ok(())
}

/// Find `robots/<name>/robot.yaml` or accept a path to a robot.yaml (or a directory holding one).
///
/// The robots directory is `$TROCAR_ROBOTS_DIR`, else the installed or source `robots/` directory
/// ([`crate::data_dir`]).
pub fn resolve_robot(name_or_path: &str) -> Result<PathBuf, RobotError> {
    let p = Path::new(name_or_path);
    if p.is_file() {
        return Ok(p.to_path_buf());
    }
    if p.is_dir() && p.join("robot.yaml").is_file() {
        return Ok(p.join("robot.yaml"));
    }
    let dir = robots_dir()?;
    let candidate = dir.join(name_or_path).join("robot.yaml");
    if !name_or_path.contains('/') && candidate.is_file() {
        return Ok(candidate);
    }
    let mut known: Vec<String> = std::fs::read_dir(&dir)
        .map(|rd| {
            rd.filter_map(std::result::Result::ok)
                .filter(|e| e.path().join("robot.yaml").is_file())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    known.sort();
    Err(RobotError::UnknownRobot {
        name: name_or_path.to_string(),
        known: if known.is_empty() {
            format!("none in {}", dir.display())
        } else {
            known.join(", ")
        },
    })
}

/// The robots directory (see [`resolve_robot`] and [`crate::data_dir`]).
pub(crate) fn robots_dir() -> Result<PathBuf, RobotError> {
    Ok(crate::data_dir::locate(crate::data_dir::DataDir::Robots)?)
}

/// Resolve `package://pkg/rel` (searching ancestors of the URDF's directory for `pkg`), `file://`,
/// absolute and URDF-relative paths. None when the file does not exist.
fn resolve_mesh(urdf_dir: &Path, uri: &str) -> Option<PathBuf> {
    let candidates: Vec<PathBuf> = if let Some(rest) = uri.strip_prefix("package://") {
        let (pkg, rel) = rest.split_once('/')?;
        let mut c = Vec::new();
        for anc in urdf_dir.ancestors() {
            if anc.file_name().is_some_and(|n| n == pkg) {
                c.push(anc.join(rel));
            }
            c.push(anc.join(pkg).join(rel));
        }
        c
    } else if let Some(rest) = uri.strip_prefix("file://") {
        vec![PathBuf::from(rest)]
    } else {
        vec![urdf_dir.join(uri)]
    };
    candidates.into_iter().find(|p| p.is_file())
}

/// The collision shapes of `tree`'s links, and the mesh URIs that did not resolve; the bytes of
/// each mesh read go into `mesh_digest` (a map built on other meshes must not match).
fn collision_shapes(
    tree: &UrdfTree,
    mesh: &dyn Fn(&str) -> Option<PathBuf>,
    mesh_digest: &mut Sha256,
) -> Result<(Vec<CollisionShape>, Vec<String>), RobotError> {
    let mut shapes = Vec::new();
    let mut missing = Vec::new();
    for (li, link) in tree.robot.links.iter().enumerate() {
        for (ci, c) in link.collision.iter().enumerate() {
            let bad = |message: String| RobotError::BadShape {
                link: link.name.clone(),
                index: ci,
                message,
            };
            check_lengths("origin.xyz", &*c.origin.xyz)
                .and_then(|()| check_angles("origin.rpy", &*c.origin.rpy))
                .and_then(|()| check_shape(&c.geometry))
                .map_err(bad)?;
            let origin = iso_xyz_rpy(*c.origin.xyz, *c.origin.rpy);
            // URDF cylinders and capsules run along z; parry's along y.
            let z_to_y = Isometry3::from_parts(
                Default::default(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            );
            let (shape, frame) = match &c.geometry {
                urdf_rs::Geometry::Box { size } => (
                    SharedShape::cuboid(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0),
                    origin,
                ),
                urdf_rs::Geometry::Sphere { radius } => (SharedShape::ball(*radius), origin),
                urdf_rs::Geometry::Cylinder { radius, length } => (
                    SharedShape::cylinder(length / 2.0, *radius),
                    origin * z_to_y,
                ),
                urdf_rs::Geometry::Capsule { radius, length } => (
                    SharedShape::capsule_y(length / 2.0, *radius),
                    origin * z_to_y,
                ),
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    let Some(path) = mesh(filename) else {
                        missing.push(filename.clone());
                        continue;
                    };
                    let s = scale.map(|s| *s).unwrap_or([1.0; 3]);
                    let hull = load_stl_hull(&path, s, mesh_digest).map_err(|message| {
                        RobotError::Mesh {
                            link: link.name.clone(),
                            path: path.display().to_string(),
                            message,
                        }
                    })?;
                    (hull, origin)
                }
            };
            let aabb = shape.compute_local_aabb();
            let (mins, maxs) = (aabb.mins, aabb.maxs);
            let lc = Vector3::new(
                (mins.x + maxs.x) / 2.0,
                (mins.y + maxs.y) / 2.0,
                (mins.z + maxs.z) / 2.0,
            );
            let half = Vector3::new(maxs.x - mins.x, maxs.y - mins.y, maxs.z - mins.z) / 2.0;
            shapes.push(CollisionShape {
                link: li,
                shape,
                link_from_shape: frame,
                bound_center: frame * Point3::from(lc),
                bound_radius: half.norm(),
            });
        }
    }
    Ok((shapes, missing))
}

/// `Err` naming the field unless the primitive's dimensions are positive and at most
/// [`MAX_LENGTH`] (a mesh: its scale factors non-zero and at most [`MAX_MESH_SCALE`]).
fn check_shape(g: &urdf_rs::Geometry) -> Result<(), String> {
    let positive = |field: &str, values: &[f64]| match values
        .iter()
        .find(|v| !(within(**v, MAX_LENGTH) && **v > 0.0))
    {
        None => Ok(()),
        Some(v) => Err(format!(
            "{field}: {v:?} is not a positive number up to {MAX_LENGTH} m"
        )),
    };
    match g {
        urdf_rs::Geometry::Box { size } => positive("box size", &**size),
        urdf_rs::Geometry::Sphere { radius } => positive("sphere radius", &[*radius]),
        urdf_rs::Geometry::Cylinder { radius, length } => positive("cylinder radius", &[*radius])
            .and_then(|()| positive("cylinder length", &[*length])),
        urdf_rs::Geometry::Capsule { radius, length } => positive("capsule radius", &[*radius])
            .and_then(|()| positive("capsule length", &[*length])),
        urdf_rs::Geometry::Mesh { scale, .. } => match scale
            .iter()
            .flat_map(|s| s.iter())
            .find(|v| !(within(**v, MAX_MESH_SCALE) && **v != 0.0))
        {
            None => Ok(()),
            Some(v) => Err(format!(
                "mesh scale: {v:?} is not a non-zero number within ±{MAX_MESH_SCALE}"
            )),
        },
    }
}

/// Convex hull of an STL file's vertices, scaled; the file at most [`MAX_MESH_BYTES`], every
/// scaled vertex within [`MAX_LENGTH`] of the link frame.
fn load_stl_hull(path: &Path, scale: [f64; 3], digest: &mut Sha256) -> Result<SharedShape, String> {
    let bytes = read_bounded(path, MAX_MESH_BYTES).map_err(|e| e.to_string())?;
    digest.update(&bytes);
    let mesh = stl_io::read_stl(&mut std::io::Cursor::new(bytes)).map_err(|e| e.to_string())?;
    let pts: Vec<parry3d_f64::math::Vector> = mesh
        .vertices
        .iter()
        .map(|v| {
            parry3d_f64::math::Vector::new(
                v[0] as f64 * scale[0],
                v[1] as f64 * scale[1],
                v[2] as f64 * scale[2],
            )
        })
        .collect();
    if let Some(v) = pts
        .iter()
        .find(|v| !v.to_array().iter().all(|c| within(*c, MAX_LENGTH)))
    {
        return Err(format!(
            "vertex {v:?} (scaled) is not within ±{MAX_LENGTH} m"
        ));
    }
    SharedShape::convex_hull(&pts).ok_or_else(|| "degenerate mesh (no convex hull)".to_string())
}

/// SHA-256 (hex) of the URDF text, the digest of the collision meshes it loaded, and the
/// map-relevant fields of the configuration (see [`Robot::model_hash`]), serialized canonically
/// (JSON of sorted maps).
pub(crate) fn kinematic_hash(config: &RobotConfig, urdf_text: &str, meshes: &str) -> String {
    let kinematic = serde_json::json!({
        "base_frame": config.base_frame,
        "locked_joints": config.locked_joints,
        "arms": config.arms,
        "allowed_collisions": config.allowed_collisions,
    });
    let mut h = Sha256::new();
    h.update(urdf_text.as_bytes());
    h.update([0u8]);
    h.update(meshes.as_bytes());
    h.update([0u8]);
    h.update(kinematic.to_string().as_bytes());
    format!("{:x}", h.finalize())
}
