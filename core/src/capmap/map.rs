//! The compact capability map: occupancy, per-bin and per-voxel counts, IK seeds, inverse map.
//!
//! Storage (one little-endian byte payload, every section 8-byte aligned; owned after a build,
//! memory-mapped after a load — the same bytes either way):
//!
//! | section | type | entries | meaning |
//! |---|---|---|---|
//! | `voxel_index` | u32 | box voxels | compact voxel id, or `u32::MAX` when no bin of it is reachable |
//! | `voxel_coords` | u32 | compact voxels | box voxel number |
//! | `voxel_counts` | u32 | compact voxels | collision-free sampled configurations in the voxel (saturating) |
//! | `voxel_bits` | u64 | compact voxels × ⌈O/64⌉ | bit `o`: orientation bin `o` of the voxel is reachable |
//! | `bin_counts` | u2 (four per byte, lowest bits first) | reachable bins | count class of each reachable bin, voxel-major (see [`encode_count`]) |
//! | `reps` | u16 | compact voxels × 6 × dof | representative configuration per voxel and approach face (±x, ±y, ±z), joints quantized over their limits; `u16::MAX` in joint 0 = none |
//! | `inverse_bits` | u64 | O × ⌈voxels/64⌉ | the same occupancy orientation-major (bit `v` of row `o`): the inverse map |
//! | `inverse_rot` | f32 | O × 4 | ee_from_base rotation (x, y, z, w) of each orientation bin centre |
//! | `directions` | f64 | directions × 3 | the lattice the map was built with (checked on load) |
//!
//! O = directions × rolls. Reachable bins are found by `voxel_index` → `voxel_bits`; their count by
//! rank (popcount) into `bin_counts`: each voxel's first rank (a prefix sum of its bits' popcounts,
//! 4 bytes per voxel) is derived when the map is opened, not stored (format 4; format 3 stored it).

use super::grid::{Bin, Grid, GridParams, VoxelBox};
use super::CapmapError;
use crate::kinematics::Frame;
use crate::robot::{Robot, Side};
use nalgebra::{Isometry3, Vector3};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// Approach faces for representative configurations: the dominant axis of E's x axis.
pub const REP_FACES: usize = 6;

/// Face (0..6 = +x, −x, +y, −y, +z, −z) of an approach direction.
#[inline]
pub(crate) fn approach_face(x: &Vector3<f64>) -> usize {
    let (ax, ay, az) = (x.x.abs(), x.y.abs(), x.z.abs());
    if ax >= ay && ax >= az {
        (x.x < 0.0) as usize
    } else if ay >= az {
        2 + (x.y < 0.0) as usize
    } else {
        4 + (x.z < 0.0) as usize
    }
}

/// One point of the convergence curve: reachable bins after `samples` sampled configurations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConvergencePoint {
    /// Configurations evaluated (FK, self-collision, D) so far: uniform samples and the
    /// completion phase's IK iterates.
    pub samples: u64,
    /// Of which drawn by the uniform sampler (the count the convergence rule doubles).
    #[serde(default)]
    pub uniform_samples: u64,
    pub reachable_bins: u64,
    pub reachable_voxels: u64,
    /// Seconds since the build started.
    pub seconds: f64,
}

/// Named byte range of the payload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Section {
    pub name: String,
    pub offset: u64,
    pub len: u64,
}

/// Everything about a map but its arrays (the file's JSON header).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapMeta {
    pub robot: String,
    pub arm: Side,
    /// [`crate::robot::Robot::model_hash`] of the model the map was built for.
    pub model_hash: String,
    pub grid: GridParams,
    /// Voxel box of the stored map (cropped to the reachable voxels).
    pub bbox: VoxelBox,
    pub dof: usize,
    pub joint_lower: Vec<f64>,
    pub joint_upper: Vec<f64>,
    /// "stratified" or "random".
    pub sampler: String,
    pub seed: u64,
    /// Whether the sampler drew the other arm's configurations and reflected them (see
    /// [`super::BuildOptions::mirrored_draws`]). Written only when set.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored_draws: bool,
    /// Sampled configurations (including those rejected for self-collision).
    pub samples: u64,
    /// Of which collision-free.
    pub collision_free: u64,
    /// Whether the build stopped by the convergence rule (false: explicit sample count).
    pub converged: bool,
    /// Growth threshold of the convergence rule (fraction per doubling).
    pub growth_threshold: f64,
    pub convergence: Vec<ConvergencePoint>,
    /// Completion-phase settings, when the phase ran (see [`super::build::Frontier`]).
    #[serde(default)]
    pub frontier: Option<super::build::Frontier>,
    /// Samples at which the completion phase started.
    #[serde(default)]
    pub frontier_from: Option<u64>,
    pub reachable_bins: u64,
    pub reachable_voxels: u64,
    pub build_seconds: f64,
    /// trocar version that built the map.
    pub built_by: String,
    /// [`super::build::BUILD_REVISION`] of the build (None: built before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build_revision: Option<u32>,
    /// [`super::BuildOptions::settings_key`] of the build (None: built before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settings_key: Option<String>,
    pub sections: Vec<Section>,
}

/// Result of a single-pose query.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Lookup {
    /// The bin of the pose, None when the pose is outside the map's box (then unreachable).
    pub bin: Option<Bin>,
    /// Configurations of the bin (0: unreachable), as the lower end of its stored count class
    /// (1, 2, 4 or 16, see [`encode_count`]).
    pub count: u8,
}

impl Lookup {
    pub fn reachable(&self) -> bool {
        self.count > 0
    }
}

pub(crate) enum Storage {
    Owned(Vec<u64>),
    Mapped { map: memmap2::Mmap, offset: usize },
}

impl Storage {
    pub(crate) fn bytes(&self) -> &[u8] {
        match self {
            Storage::Owned(v) => bytemuck::cast_slice(v),
            Storage::Mapped { map, offset } => &map[*offset..],
        }
    }
}

/// Resolved section ranges (byte ranges of the payload).
#[derive(Debug, Clone, Default)]
pub(crate) struct Ranges {
    pub voxel_index: Range<usize>,
    pub voxel_coords: Range<usize>,
    pub voxel_counts: Range<usize>,
    pub voxel_bits: Range<usize>,
    pub bin_counts: Range<usize>,
    pub reps: Range<usize>,
    pub inverse_bits: Range<usize>,
    pub inverse_rot: Range<usize>,
    pub directions: Range<usize>,
}

pub(crate) const SECTION_NAMES: [&str; 9] = [
    "voxel_index",
    "voxel_coords",
    "voxel_counts",
    "voxel_bits",
    "bin_counts",
    "reps",
    "inverse_bits",
    "inverse_rot",
    "directions",
];

/// A capability map of one arm. Immutable, `Send + Sync`.
pub struct CapabilityMap {
    meta: MapMeta,
    grid: Grid,
    storage: Storage,
    r: Ranges,
    /// u64 words per voxel in `voxel_bits`.
    words: usize,
    /// u64 words per orientation in `inverse_bits`.
    inv_words: usize,
    voxels: usize,
    /// Index of each compact voxel's first reachable bin in `bin_counts` (voxels + 1 entries).
    rank: Vec<u32>,
}

impl std::fmt::Debug for CapabilityMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CapabilityMap")
            .field("robot", &self.meta.robot)
            .field("arm", &self.meta.arm)
            .field("grid", &self.meta.grid)
            .field("reachable_bins", &self.meta.reachable_bins)
            .finish()
    }
}

/// Sizes that determine the section lengths (None when they overflow).
fn expected_lens(meta: &MapMeta, voxels: usize) -> Option<[usize; 9]> {
    let o = meta.grid.orientations();
    let m = |a: usize, b: usize| a.checked_mul(b);
    let count = meta
        .bbox
        .dims
        .iter()
        .try_fold(1usize, |a, &d| m(a, d as usize))?;
    Some([
        m(count, 4)?,
        m(voxels, 4)?,
        m(voxels, 4)?,
        m(m(voxels, o.div_ceil(64))?, 8)?,
        (meta.reachable_bins as usize).div_ceil(4),
        m(m(m(voxels, super::map::REP_FACES)?, meta.dof)?, 2)?,
        m(m(o, voxels.div_ceil(64))?, 8)?,
        m(o, 16)?,
        m(meta.grid.directions as usize, 24)?,
    ])
}

/// The section table of `meta` checked against a payload of `payload` bytes: names, alignment,
/// bounds and the lengths the header implies (before anything is sized by the header).
pub(crate) fn check_sections(meta: &MapMeta, payload: usize) -> Result<(Ranges, usize), String> {
    if meta.sections.len() != SECTION_NAMES.len() {
        return Err(format!(
            "{} sections, expected {}",
            meta.sections.len(),
            SECTION_NAMES.len()
        ));
    }
    if meta.joint_lower.len() != meta.dof || meta.joint_upper.len() != meta.dof {
        return Err("joint limits do not match the dof".into());
    }
    let coords_len = meta.sections[1].len as usize;
    if !coords_len.is_multiple_of(4) {
        return Err("voxel_coords section has a bad length".into());
    }
    let voxels = coords_len / 4;
    let want = expected_lens(meta, voxels).ok_or("the header's sizes overflow")?;
    let mut ranges = Vec::new();
    for (i, (s, name)) in meta.sections.iter().zip(SECTION_NAMES).enumerate() {
        if s.name != name {
            return Err(format!("section {i} is '{}', expected '{name}'", s.name));
        }
        let (o, l) = (s.offset as usize, s.len as usize);
        if o % 8 != 0 || o.checked_add(l).is_none_or(|e| e > payload) {
            return Err(format!(
                "section '{name}' [{o}, +{l}) is misaligned or outside the payload"
            ));
        }
        if l != want[i] {
            return Err(format!(
                "section '{name}' has {l} bytes, expected {}",
                want[i]
            ));
        }
        ranges.push(o..o + l);
    }
    let r = Ranges {
        voxel_index: ranges[0].clone(),
        voxel_coords: ranges[1].clone(),
        voxel_counts: ranges[2].clone(),
        voxel_bits: ranges[3].clone(),
        bin_counts: ranges[4].clone(),
        reps: ranges[5].clone(),
        inverse_bits: ranges[6].clone(),
        inverse_rot: ranges[7].clone(),
        directions: ranges[8].clone(),
    };
    Ok((r, voxels))
}

/// Each voxel's first rank (the prefix sum of its bits' popcounts; voxels + 1 entries, truncated to
/// u32) and the total, with the POPCNT instruction where the CPU has it (the baseline x86-64 build
/// counts bits in software, several times slower on a 60-MB map).
fn prefix_ranks(bits: &[u64], words: usize) -> (Vec<u32>, u64) {
    #[inline(always)]
    fn body(bits: &[u64], words: usize) -> (Vec<u32>, u64) {
        let mut rank = Vec::with_capacity(bits.len() / words.max(1) + 1);
        let mut total = 0u64;
        rank.push(0u32);
        for v in bits.chunks_exact(words.max(1)) {
            total += v.iter().map(|w| w.count_ones() as u64).sum::<u64>();
            rank.push(total as u32);
        }
        (rank, total)
    }
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "popcnt")]
        unsafe fn with_popcnt(bits: &[u64], words: usize) -> (Vec<u32>, u64) {
            body(bits, words)
        }
        if std::arch::is_x86_feature_detected!("popcnt") {
            // SAFETY: the CPU has POPCNT (checked just above).
            return unsafe { with_popcnt(bits, words) };
        }
    }
    body(bits, words)
}

impl CapabilityMap {
    /// Assemble a map from its metadata (sections filled in here) and arrays.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_parts(
        mut meta: MapMeta,
        grid: Grid,
        voxel_index: &[u32],
        voxel_coords: &[u32],
        voxel_counts: &[u32],
        voxel_bits: &[u64],
        bin_counts: &[u8],
        reps: &[u16],
        inverse_bits: &[u64],
        inverse_rot: &[f32],
        directions: &[f64],
    ) -> CapabilityMap {
        let parts: [&[u8]; 9] = [
            bytemuck::cast_slice(voxel_index),
            bytemuck::cast_slice(voxel_coords),
            bytemuck::cast_slice(voxel_counts),
            bytemuck::cast_slice(voxel_bits),
            bin_counts,
            bytemuck::cast_slice(reps),
            bytemuck::cast_slice(inverse_bits),
            bytemuck::cast_slice(inverse_rot),
            bytemuck::cast_slice(directions),
        ];
        let total: usize = parts.iter().map(|p| p.len().div_ceil(8) * 8).sum();
        let mut buf = vec![0u64; total / 8];
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut buf);
        let mut off = 0;
        meta.sections.clear();
        for (name, p) in SECTION_NAMES.iter().zip(parts) {
            bytes[off..off + p.len()].copy_from_slice(p);
            meta.sections.push(super::map::Section {
                name: name.to_string(),
                offset: off as u64,
                len: p.len() as u64,
            });
            off += p.len().div_ceil(8) * 8;
        }
        Self::from_storage(
            meta,
            grid,
            Storage::Owned(buf),
            std::path::Path::new("<memory>"),
        )
        .expect("a freshly built map is consistent")
    }

    /// Check the section table against the metadata and wrap the storage.
    pub(crate) fn from_storage(
        meta: MapMeta,
        grid: Grid,
        storage: Storage,
        path: &std::path::Path,
    ) -> Result<CapabilityMap, CapmapError> {
        let bad = |message: String| CapmapError::BadHeader {
            path: path.to_path_buf(),
            message,
        };
        let (r, voxels) = check_sections(&meta, storage.bytes().len()).map_err(bad)?;
        let words = meta.grid.orientations().div_ceil(64);
        let mut map = CapabilityMap {
            meta,
            grid,
            storage,
            r,
            words,
            inv_words: voxels.div_ceil(64),
            voxels,
            rank: Vec::new(),
        };
        let (rank, total) = prefix_ranks(map.voxel_bits(), words);
        if total > u32::MAX as u64 {
            return Err(bad("more reachable bins than a u32 counts".into()));
        }
        if total != map.meta.reachable_bins {
            return Err(bad(format!(
                "voxel_bits hold {total} reachable bins, the header says {}",
                map.meta.reachable_bins
            )));
        }
        map.rank = rank;
        // Internal consistency that the lookup relies on (cheap: O(voxels)).
        let idx = map.voxel_index();
        let coords = map.voxel_coords_arr();
        for (c, &b) in coords.iter().enumerate() {
            if b as usize >= idx.len() || idx[b as usize] != c as u32 {
                return Err(bad("voxel_index and voxel_coords disagree".into()));
            }
        }
        if idx
            .iter()
            .filter(|&&i| i != u32::MAX)
            .any(|&i| i as usize >= voxels)
        {
            return Err(bad("voxel_index points past the compact voxels".into()));
        }
        super::consistency::check_bits(&map).map_err(bad)?;
        Ok(map)
    }

    pub fn meta(&self) -> &MapMeta {
        &self.meta
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    pub fn arm(&self) -> Side {
        self.meta.arm
    }

    /// Whether this map was built for `robot`: the same model hash (URDF and the kinematic part
    /// of robot.yaml) and name. Refused as [`CapmapError::WrongRobot`].
    pub(crate) fn check_robot(&self, robot: &Robot) -> Result<(), CapmapError> {
        if self.meta.model_hash != robot.model_hash || self.meta.robot != robot.name() {
            return Err(CapmapError::WrongRobot {
                map_robot: self.meta.robot.clone(),
                map: self.meta.model_hash.chars().take(12).collect(),
                given_robot: robot.name().to_string(),
                given: robot.model_hash.chars().take(12).collect(),
            });
        }
        Ok(())
    }

    /// The payload bytes (what the file stores after its header).
    pub fn payload(&self) -> &[u8] {
        self.storage.bytes()
    }

    fn sl<T: bytemuck::Pod>(&self, r: &Range<usize>) -> &[T] {
        bytemuck::cast_slice(&self.storage.bytes()[r.clone()])
    }

    pub(crate) fn voxel_index(&self) -> &[u32] {
        self.sl(&self.r.voxel_index)
    }
    fn voxel_coords_arr(&self) -> &[u32] {
        self.sl(&self.r.voxel_coords)
    }
    fn voxel_rank(&self) -> &[u32] {
        &self.rank
    }
    pub(crate) fn voxel_bits(&self) -> &[u64] {
        self.sl(&self.r.voxel_bits)
    }
    pub(crate) fn bin_counts(&self) -> &[u8] {
        &self.storage.bytes()[self.r.bin_counts.clone()]
    }
    pub(crate) fn inverse_bits(&self) -> &[u64] {
        self.sl(&self.r.inverse_bits)
    }
    pub(crate) fn inverse_rot(&self) -> &[f32] {
        self.sl(&self.r.inverse_rot)
    }
    /// Lattice directions stored in the map.
    pub(crate) fn stored_directions(&self) -> &[f64] {
        self.sl(&self.r.directions)
    }
    /// Index of compact voxel `c`'s first reachable bin in voxel-major order (`c` up to the count).
    pub(crate) fn voxel_rank_at(&self, c: usize) -> u32 {
        self.voxel_rank()[c]
    }
    pub(crate) fn words_per_orientation(&self) -> usize {
        self.inv_words
    }

    /// Voxels with at least one reachable bin.
    pub fn reachable_voxel_count(&self) -> usize {
        self.voxels
    }

    /// Reachable bins.
    pub fn reachable_bin_count(&self) -> u64 {
        self.meta.reachable_bins
    }

    /// Box voxel number of compact voxel `c` (0..reachable_voxel_count()).
    pub fn compact_voxel(&self, c: usize) -> u32 {
        self.voxel_coords_arr()[c]
    }

    /// Compact id of box voxel `v`, None when no bin of it is reachable.
    #[inline]
    pub fn compact_id(&self, v: u32) -> Option<usize> {
        let i = *self.voxel_index().get(v as usize)?;
        (i != u32::MAX).then_some(i as usize)
    }

    /// Collision-free configurations sampled in compact voxel `c`.
    pub fn voxel_configurations(&self, c: usize) -> u32 {
        self.sl::<u32>(&self.r.voxel_counts)[c]
    }

    /// Reachable orientation bins of compact voxel `c`.
    pub fn voxel_orientations(&self, c: usize) -> u32 {
        let rank = self.voxel_rank();
        rank[c + 1] - rank[c]
    }

    /// Orientation bitset of compact voxel `c` (bit `o` = orientation `o` reachable).
    pub(crate) fn voxel_orientation_bits(&self, c: usize) -> &[u64] {
        &self.voxel_bits()[c * self.words..(c + 1) * self.words]
    }

    /// Whether orientation `o` of compact voxel `c` is reachable ([`Self::compact_count`] > 0).
    #[inline]
    pub(crate) fn compact_reachable(&self, c: usize, o: u32) -> bool {
        let w = self.voxel_bits()[c * self.words + o as usize / 64];
        w >> (o % 64) & 1 == 1
    }

    /// Configuration count of orientation `o` in compact voxel `c` (0 when unreachable).
    #[inline]
    pub(crate) fn compact_count(&self, c: usize, o: u32) -> u8 {
        let bits = &self.voxel_bits()[c * self.words..(c + 1) * self.words];
        let (w, b) = (o as usize / 64, o % 64);
        if bits[w] >> b & 1 == 0 {
            return 0;
        }
        let mut rank = self.voxel_rank()[c] as usize;
        for x in &bits[..w] {
            rank += x.count_ones() as usize;
        }
        rank += (bits[w] & ((1u64 << b) - 1)).count_ones() as usize;
        count_at(self.bin_counts(), rank)
    }

    /// Configuration count of a bin (0 when unreachable).
    #[inline]
    pub fn bin_count(&self, b: Bin) -> u8 {
        match self.compact_id(b.voxel) {
            Some(c) => self.compact_count(c, b.orientation),
            None => 0,
        }
    }

    /// Whether a bin is reachable.
    pub fn reachable(&self, b: Bin) -> bool {
        self.bin_count(b) > 0
    }

    /// M(D(pose)): the bin of `base_from_ee` and its count.
    ///
    /// ```
    /// # use trocar::capmap::{build, BuildOptions, GridParams};
    /// # use trocar::robot::{Robot, resolve_robot, Side};
    /// # let Ok(path) = resolve_robot("g1") else { return };
    /// let robot = Robot::load(&path).unwrap();
    /// let opts = BuildOptions {
    ///     grid: GridParams { voxel: 0.1, directions: 12, rolls: 4 },
    ///     samples: Some(200_000),
    ///     ..BuildOptions::default()
    /// };
    /// let (map, _) = build(&robot, Side::Left, &opts, &|_| {}).unwrap();
    /// let arm = robot.arm(Side::Left);
    /// let pose = trocar::kinematics::fk(arm, &mut trocar::kinematics::ArmScratch::new(arm), &arm.nominal);
    /// assert!(map.lookup(&pose).reachable());
    /// // Far beyond the arm's reach: unreachable (an outcome, not an error).
    /// let far = nalgebra::Isometry3::translation(5.0, 0.0, 0.0);
    /// assert!(!map.lookup(&far).reachable());
    /// ```
    #[inline]
    pub fn lookup(&self, base_from_ee: &Isometry3<f64>) -> Lookup {
        self.lookup_frame(&Frame::from_iso(base_from_ee))
    }

    /// [`Self::lookup`] on a [`Frame`].
    #[inline]
    pub(crate) fn lookup_frame(&self, f: &Frame) -> Lookup {
        let Some(v) = self.grid.voxel_of(&f.p) else {
            return Lookup {
                bin: None,
                count: 0,
            };
        };
        let orientation = self.grid.orientation_of(&f.r);
        let bin = Bin {
            voxel: v,
            orientation,
        };
        Lookup {
            bin: Some(bin),
            count: self.bin_count(bin),
        }
    }

    /// Representative joint configuration for IK seeding of a bin: the stored configuration of the
    /// bin's voxel for its approach face, else of the voxel's nearest face that has one.
    pub fn representative(&self, b: Bin) -> Option<Vec<f64>> {
        let c = self.compact_id(b.voxel)?;
        let (k, _) = self.grid.split(b.orientation);
        let d = self.grid.lattice().direction(k as usize);
        // The voxel's faces by how well their axis matches the direction (dominant face first).
        let axis_dot = |f: usize| {
            if f.is_multiple_of(2) {
                d[f / 2]
            } else {
                -d[f / 2]
            }
        };
        let mut order: Vec<usize> = (0..REP_FACES).collect();
        order.sort_by(|&a, &b| axis_dot(b).total_cmp(&axis_dot(a)));
        order
            .into_iter()
            .find_map(|f| self.representative_face(c, f))
    }

    /// The stored configuration of compact voxel `c`, approach face `f`.
    pub(crate) fn representative_face(&self, c: usize, f: usize) -> Option<Vec<f64>> {
        let dof = self.meta.dof;
        let reps: &[u16] = self.sl(&self.r.reps);
        let q = &reps[(c * REP_FACES + f) * dof..(c * REP_FACES + f + 1) * dof];
        if q[0] == u16::MAX {
            return None;
        }
        Some(
            q.iter()
                .enumerate()
                .map(|(i, &u)| dequantize(u, self.meta.joint_lower[i], self.meta.joint_upper[i]))
                .collect(),
        )
    }

    /// Iterate over every reachable bin (voxel-major) with its count.
    pub fn reachable_bins(&self) -> impl Iterator<Item = (Bin, u8)> + '_ {
        let o = self.grid.orientations();
        (0..self.voxels).flat_map(move |c| {
            let v = self.compact_voxel(c);
            let bits = self.voxel_orientation_bits(c);
            let base = self.voxel_rank()[c] as usize;
            let counts = self.bin_counts();
            let mut i = 0usize;
            (0..o as u32).filter_map(move |ori| {
                if bits[ori as usize / 64] >> (ori % 64) & 1 == 1 {
                    let n = count_at(counts, base + i);
                    i += 1;
                    Some((
                        Bin {
                            voxel: v,
                            orientation: ori,
                        },
                        n,
                    ))
                } else {
                    None
                }
            })
        })
    }

    /// Bytes of the stored arrays.
    pub(crate) fn payload_len(&self) -> usize {
        self.storage.bytes().len()
    }
}

/// Lower ends of the four count classes: 1, 2–3, 4–15, 16 and more (powers of four: a log
/// scale for pictures and an order for IK seeds; 2 bits per reachable bin keep the largest map,
/// H1-2's 7·10⁷ bins at the reference grid, within the file budget).
const CLASS_LOW: [u8; 4] = [1, 2, 4, 16];

/// Count class (0..=3) of a reachable bin's configuration count `n` (saturating u8; 0, a bin
/// reached only by the completion phase, is class 0 like 1).
#[inline]
pub fn encode_count(n: u8) -> u8 {
    match n {
        0..=1 => 0,
        2..=3 => 1,
        4..=15 => 2,
        _ => 3,
    }
}

/// The count a class stands for: its lower end (≥ 1).
#[inline]
pub(crate) fn decode_count(c: u8) -> u8 {
    CLASS_LOW[(c & 3) as usize]
}

/// The `i`-th 2-bit class of a packed array, decoded.
#[inline]
fn count_at(b: &[u8], i: usize) -> u8 {
    decode_count(b[i / 4] >> ((i % 4) * 2))
}

/// Pack count classes four per byte (lowest bits first).
pub(crate) fn pack_counts(counts: &[u8]) -> Vec<u8> {
    counts
        .chunks(4)
        .map(|c| {
            c.iter()
                .enumerate()
                .fold(0u8, |a, (k, &n)| a | encode_count(n) << (2 * k))
        })
        .collect()
}

/// Joint value → u16 over [lo, hi] (65534 steps; `u16::MAX` is reserved for "none").
#[inline]
pub fn quantize(q: f64, lo: f64, hi: f64) -> u16 {
    if hi <= lo {
        return 0;
    }
    let t = ((q - lo) / (hi - lo)).clamp(0.0, 1.0);
    (t * 65534.0).round() as u16
}

/// Inverse of [`quantize`].
#[inline]
pub(crate) fn dequantize(u: u16, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (u.min(65534) as f64 / 65534.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ranks derived on load (POPCNT path where the CPU has it) are the prefix sums of a
    /// plain bit-by-bit count.
    #[test]
    fn prefix_ranks_are_prefix_sums_of_the_set_bits() {
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let bits: Vec<u64> = (0..19 * 300)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                if i % 7 == 0 {
                    0
                } else {
                    x
                }
            })
            .collect();
        let (rank, total) = prefix_ranks(&bits, 19);
        let mut want = vec![0u32];
        let mut t = 0u64;
        for v in bits.chunks_exact(19) {
            t += v
                .iter()
                .map(|w| (0..64).filter(|b| w >> b & 1 == 1).count() as u64)
                .sum::<u64>();
            want.push(t as u32);
        }
        assert_eq!(rank, want);
        assert_eq!(total, t);
    }

    #[test]
    fn count_classes_round_trip_to_their_lower_end() {
        let mut last = 0;
        for n in 0..=255u8 {
            let c = encode_count(n);
            assert!(c <= 3, "{n} -> {c}");
            assert!(c >= last, "classes are monotone");
            last = c;
            let d = decode_count(c);
            assert!(d <= n.max(1) && d >= 1, "{n} -> {c} -> {d}");
            assert_eq!(encode_count(d), c, "the lower end is in its class");
        }
        assert_eq!(
            [1, 2, 3, 4, 15, 16, 255].map(encode_count),
            [0, 1, 1, 2, 2, 3, 3]
        );
        let packed = pack_counts(&[1, 200, 7, 2, 3]);
        assert_eq!(packed.len(), 2);
        assert_eq!(
            (0..5).map(|i| count_at(&packed, i)).collect::<Vec<_>>(),
            [1, 16, 4, 2, 2]
        );
    }
}
