//! From the merged accumulator to the map: the header, the box cropped to the reachable voxels,
//! and the map's sections (occupancy per voxel and transposed, count classes, IK seeds).

use super::super::grid::Grid;
use super::super::map::{pack_counts, CapabilityMap, MapMeta, REP_FACES};
use super::super::VoxelBox;
use super::accumulate::{voxel_reached, Acc};
use super::options::{BuildOptions, BUILD_REVISION};
use super::stages::Sampled;
use crate::robot::{Robot, Side};
use nalgebra::{Rotation3, UnitQuaternion};
use std::time::Instant;

/// The header of the map of `side` of `robot` built with `opts` (the counts of the map itself
/// are filled in by [`compact`]).
pub(super) fn map_meta(
    robot: &Robot,
    side: Side,
    opts: &BuildOptions,
    grid: &Grid,
    acc: &Acc,
    sampled: &Sampled,
) -> MapMeta {
    let arm = robot.arm(side);
    MapMeta {
        robot: robot.name().to_string(),
        arm: side,
        model_hash: robot.model_hash.clone(),
        grid: opts.grid,
        bbox: grid.bbox,
        dof: arm.dof(),
        joint_lower: arm.lower.clone(),
        joint_upper: arm.upper.clone(),
        sampler: opts.sampler.name().to_string(),
        seed: opts.seed,
        mirrored_draws: opts.mirrored_draws,
        samples: acc.samples,
        collision_free: acc.free,
        converged: sampled.converged,
        growth_threshold: opts.growth_threshold,
        convergence: sampled.curve.clone(),
        frontier: opts
            .frontier
            .clone()
            .filter(|_| sampled.frontier_from.is_some()),
        frontier_from: sampled.frontier_from,
        reachable_bins: 0,
        reachable_voxels: 0,
        build_seconds: 0.0,
        built_by: format!("trocar {}", env!("CARGO_PKG_VERSION")),
        build_revision: Some(BUILD_REVISION),
        settings_key: Some(opts.settings_key()),
        sections: Vec::new(),
    }
}

/// The per-voxel sections of the reachable voxels, in the order of the cropped box.
#[derive(Default)]
struct Rows {
    voxel_index: Vec<u32>,
    voxel_coords: Vec<u32>,
    voxel_counts: Vec<u32>,
    voxel_bits: Vec<u64>,
    bin_counts: Vec<u8>,
    reps: Vec<u16>,
}

/// Crop to the reachable voxels and lay out the map's sections.
pub(super) fn compact(mut meta: MapMeta, grid: &Grid, acc: &Acc, t0: Instant) -> CapabilityMap {
    let o = grid.orientations();
    let bbox = cropped_box(grid, acc);
    let out = grid.with_box(bbox);
    let rows = voxel_rows(grid, &out, bbox, acc, meta.dof);
    let nvox = rows.voxel_coords.len();
    let inverse_bits = transposed(&rows.voxel_bits, o, nvox);
    let inverse_rot = inverse_rotations(&out);
    let directions: Vec<f64> = out
        .lattice()
        .directions()
        .iter()
        .flat_map(|d| [d.x, d.y, d.z])
        .collect();
    meta.bbox = bbox;
    meta.reachable_bins = rows.bin_counts.len() as u64;
    meta.reachable_voxels = nvox as u64;
    meta.build_seconds = t0.elapsed().as_secs_f64();
    CapabilityMap::from_parts(
        meta,
        out,
        &rows.voxel_index,
        &rows.voxel_coords,
        &rows.voxel_counts,
        &rows.voxel_bits,
        &pack_counts(&rows.bin_counts),
        &rows.reps,
        &inverse_bits,
        &inverse_rot,
        &directions,
    )
}

/// The smallest box holding every reached voxel.
fn cropped_box(grid: &Grid, acc: &Acc) -> VoxelBox {
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for v in 0..grid.voxel_count() {
        if voxel_reached(acc, v) {
            let c = grid.voxel_coords(v as u32);
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
    }
    VoxelBox {
        lo,
        dims: [
            (hi[0] - lo[0] + 1) as u32,
            (hi[1] - lo[1] + 1) as u32,
            (hi[2] - lo[2] + 1) as u32,
        ],
    }
}

/// The rows of the reached voxels of `out` (the grid cropped to `bbox`) from `acc` (over the
/// build grid `grid`): occupancy bits, bin counts (a marked bin counts at least 1) and seeds.
fn voxel_rows(grid: &Grid, out: &Grid, bbox: VoxelBox, acc: &Acc, dof: usize) -> Rows {
    let o = grid.orientations();
    let words = o.div_ceil(64);
    let mut rows = Rows {
        voxel_index: vec![u32::MAX; bbox.count()],
        ..Rows::default()
    };
    for nv in 0..bbox.count() as u32 {
        let c = out.voxel_coords(nv);
        let v = grid
            .voxel_number(c)
            .expect("the cropped box lies in the build box") as usize;
        if !voxel_reached(acc, v) {
            continue;
        }
        rows.voxel_index[nv as usize] = rows.voxel_coords.len() as u32;
        rows.voxel_coords.push(nv);
        rows.voxel_counts.push(acc.vox[v].max(1));
        let row = &acc.counts[v * o..(v + 1) * o];
        let mut bits = vec![0u64; words];
        for (ori, &n) in row.iter().enumerate() {
            let k = v * o + ori;
            let marked = acc
                .marks
                .get(k / 64)
                .is_some_and(|m| m >> (k % 64) & 1 == 1);
            let n = if n == 0 && marked { 1 } else { n };
            if n > 0 {
                bits[ori / 64] |= 1 << (ori % 64);
                rows.bin_counts.push(n);
            }
        }
        rows.voxel_bits.extend_from_slice(&bits);
        for f in 0..REP_FACES {
            let s = v * REP_FACES + f;
            if acc.rep_key[s] == u64::MAX {
                rows.reps.extend(std::iter::repeat_n(u16::MAX, dof));
            } else {
                rows.reps
                    .extend_from_slice(&acc.rep_q[s * dof..(s + 1) * dof]);
            }
        }
    }
    rows
}

/// The occupancy transposed (the stored inverse map): per orientation, a bitset of the `nvox`
/// reached voxels.
fn transposed(voxel_bits: &[u64], o: usize, nvox: usize) -> Vec<u64> {
    let words = o.div_ceil(64);
    let inv_words = nvox.div_ceil(64);
    let mut inverse_bits = vec![0u64; o * inv_words];
    for c in 0..nvox {
        let bits = &voxel_bits[c * words..(c + 1) * words];
        for (w, &x) in bits.iter().enumerate() {
            let mut x = x;
            while x != 0 {
                let b = x.trailing_zeros() as usize;
                x &= x - 1;
                let ori = w * 64 + b;
                inverse_bits[ori * inv_words + c / 64] |= 1 << (c % 64);
            }
        }
    }
    inverse_bits
}

/// Every orientation bin's inverse rotation as a quaternion (x, y, z, w).
fn inverse_rotations(out: &Grid) -> Vec<f32> {
    let o = out.orientations();
    let mut inverse_rot = Vec::with_capacity(o * 4);
    for ori in 0..o as u32 {
        let r = out.orientation_matrix(ori);
        let q =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r.transpose()));
        let q = q.quaternion();
        inverse_rot.extend_from_slice(&[q.i as f32, q.j as f32, q.k as f32, q.w as f32]);
    }
    inverse_rot
}
