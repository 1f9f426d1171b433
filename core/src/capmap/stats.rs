//! Summaries of a map (workspace extent, reachable voxels, orientations per voxel) and the
//! aggregates drawn by `trocar capmap plot` (reference Fig. 3): voxel slices coloured by
//! configuration count, and reachability per approach direction and per roll.

use super::map::CapabilityMap;
use nalgebra::Vector3;
use serde::Serialize;

/// Workspace summary of a map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapStats {
    pub reachable_bins: u64,
    pub reachable_voxels: u64,
    /// Orientation bins per voxel (directions × rolls).
    pub orientations_per_voxel: usize,
    /// Mean reachable orientation bins over reachable voxels.
    pub mean_orientations_per_voxel: f64,
    pub max_orientations_per_voxel: u32,
    /// Reachable voxels with at least half of their orientation bins reachable.
    pub dexterous_voxels: u64,
    /// Base-frame bounding box of the reachable voxels (m, voxel faces).
    pub extent_min: [f64; 3],
    pub extent_max: [f64; 3],
    /// Reachable volume (m³) = voxels × edge³.
    pub volume: f64,
    /// Largest distance of a reachable voxel centre from `origin` (m), if given.
    pub max_distance: Option<f64>,
}

impl CapabilityMap {
    /// Summary; `origin` (e.g. the shoulder) is used for the largest distance.
    pub fn stats(&self, origin: Option<Vector3<f64>>) -> MapStats {
        let g = self.grid();
        let n = self.reachable_voxel_count();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let mut sum = 0u64;
        let mut max = 0u32;
        let mut dex = 0u64;
        let mut far: f64 = 0.0;
        let half = g.params.voxel / 2.0;
        for c in 0..n {
            let p = g.voxel_center(self.compact_voxel(c));
            for a in 0..3 {
                lo[a] = lo[a].min(p[a] - half);
                hi[a] = hi[a].max(p[a] + half);
            }
            let k = self.voxel_orientations(c);
            sum += k as u64;
            max = max.max(k);
            if 2 * k as usize >= g.orientations() {
                dex += 1;
            }
            if let Some(o) = origin {
                far = far.max((p - o).norm());
            }
        }
        MapStats {
            reachable_bins: self.reachable_bin_count(),
            reachable_voxels: n as u64,
            orientations_per_voxel: g.orientations(),
            mean_orientations_per_voxel: if n > 0 { sum as f64 / n as f64 } else { 0.0 },
            max_orientations_per_voxel: max,
            dexterous_voxels: dex,
            extent_min: lo,
            extent_max: hi,
            volume: n as f64 * g.params.voxel.powi(3),
            max_distance: origin.map(|_| far),
        }
    }

    /// A planar slice through the voxel grid: for the voxel layer with integer coordinate `index`
    /// along `axis` (0 = x, 1 = y, 2 = z), every reachable voxel as
    /// (integer coordinates, configurations, reachable orientation bins).
    pub fn slice(&self, axis: usize, index: i32) -> Vec<([i32; 3], u32, u32)> {
        let g = self.grid();
        (0..self.reachable_voxel_count())
            .filter_map(|c| {
                let v = self.compact_voxel(c);
                let xyz = g.voxel_coords(v);
                (xyz[axis] == index).then(|| {
                    (
                        xyz,
                        self.voxel_configurations(c),
                        self.voxel_orientations(c),
                    )
                })
            })
            .collect()
    }

    /// Configurations aggregated over voxels and rolls, per approach direction; and the number of
    /// reachable bins per direction.
    pub fn direction_totals(&self) -> (Vec<u64>, Vec<u64>) {
        let g = self.grid();
        let rolls = g.params.rolls;
        let mut conf = vec![0u64; g.params.directions as usize];
        let mut bins = vec![0u64; g.params.directions as usize];
        for (b, n) in self.reachable_bins() {
            let d = (b.orientation / rolls) as usize;
            conf[d] += n as u64;
            bins[d] += 1;
        }
        (conf, bins)
    }

    /// Configurations aggregated over voxels and directions, per roll bin; and reachable bins per roll.
    pub fn roll_totals(&self) -> (Vec<u64>, Vec<u64>) {
        let g = self.grid();
        let rolls = g.params.rolls;
        let mut conf = vec![0u64; rolls as usize];
        let mut bins = vec![0u64; rolls as usize];
        for (b, n) in self.reachable_bins() {
            let r = (b.orientation % rolls) as usize;
            conf[r] += n as u64;
            bins[r] += 1;
        }
        (conf, bins)
    }
}
