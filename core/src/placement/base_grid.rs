//! Base bins D_B (reference eq. set_base, D_B): b = (x, y, z, ψ) discretized as planar cells
//! (x, y, ψ) whose footprint lies inside the admissible region S_B, times **relative heights**.
//!
//! The world z of the pelvis is fixed by the robot (standing height, minus a crouch within
//! `crouch_range`), so what the search varies is the height of the base relative to the patient,
//! through the OR table's adjustable height h: r = z_B − h. With h = h_lo + i·Δ and a crouch
//! c = c_lo + j·Δ, r = (z_stand − c_lo − h_lo) − (i + j)·Δ, so relative-height bin k = i + j
//! (one bin per table height when the robot does not crouch). The chosen table height is reported.
//!
//! Planar cells are `step` squares on a window around the targets (clipped to the room). Each cell
//! (x, y, ψ) records at which (table height, crouch) pairs S_B admits it ([`BaseRegion::admits_at`]:
//! under the 3D stance rule the body must clear the top at that height); a cell is kept when some
//! pair admits it, and [`BaseGrid::admits`] answers for a base bin at a table height.
//! Base-bin index `m = planar · n_rel + k`.

use super::PlacementError;
use crate::robot::RobotConfig;
use crate::task::base_region::{BasePose, BaseRegion, Rect2};
use crate::task::procedure::Procedure;
use nalgebra::Vector2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Resolution of the base bins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaseGridOptions {
    /// Planar cell edge (m).
    pub step: f64,
    /// Yaw bin width (deg).
    pub yaw_step_deg: f64,
    /// Table-height (and crouch) step Δ (m).
    pub height_step: f64,
}

impl Default for BaseGridOptions {
    fn default() -> Self {
        BaseGridOptions {
            step: 0.05,
            yaw_step_deg: 15.0,
            height_step: 0.04,
        }
    }
}

impl BaseGridOptions {
    pub fn validate(&self) -> Result<(), PlacementError> {
        let bad = |f: &str, m: String| Err(PlacementError::options(f, m));
        if !(self.step.is_finite() && self.step >= 0.005 && self.step <= 1.0) {
            return bad(
                "grid.step",
                format!("{} m is outside [0.005, 1]", self.step),
            );
        }
        if !(self.yaw_step_deg.is_finite()
            && self.yaw_step_deg >= 0.5
            && self.yaw_step_deg <= 180.0)
        {
            return bad(
                "grid.yaw_step_deg",
                format!("{} is outside [0.5, 180]", self.yaw_step_deg),
            );
        }
        if !(self.height_step.is_finite() && self.height_step >= 0.002 && self.height_step <= 1.0) {
            return bad(
                "grid.height_step",
                format!("{} m is outside [0.002, 1]", self.height_step),
            );
        }
        Ok(())
    }
}

/// The base bins of one robot in one procedure.
#[derive(Debug, Clone)]
pub struct BaseGrid {
    pub x0: f64,
    pub y0: f64,
    pub step: f64,
    pub nx: usize,
    pub ny: usize,
    /// Yaw bin centres ψ_b (rad), b = 0..n.
    pub yaws: Vec<f64>,
    /// Table heights h_i (m).
    pub table_heights: Vec<f64>,
    /// Crouch levels c_j (m), at least one.
    pub crouches: Vec<f64>,
    pub standing_z: f64,
    pub dh: f64,
    inv_step: f64,
    inv_dh: f64,
    /// r_0 = z_stand − c_lo − h_lo; r_k = r_0 − k·Δ.
    pub rel0: f64,
    pub n_rel: usize,
    /// (b · nx + ix) · ny + iy → compact planar index, or `u32::MAX` (yaw-major).
    planar_index: Vec<u32>,
    /// Compact planar cells (ix, iy, b).
    planar: Vec<[u16; 3]>,
    /// Per planar cell: bit `i · crouches + j` set when S_B admits it at table height i, crouch j.
    admitted: Vec<u64>,
}

/// Marks an inadmissible planar cell.
pub const NONE: u32 = u32::MAX;

impl BaseGrid {
    /// [`Self::new`] for a robot of `robot` at `procedure`'s table: its table height range, the
    /// robot's standing base height and crouch range.
    pub fn for_robot(
        region: &BaseRegion,
        window: Rect2,
        procedure: &Procedure,
        robot: &RobotConfig,
        opts: &BaseGridOptions,
    ) -> Result<BaseGrid, PlacementError> {
        Self::new(
            region,
            window,
            procedure.table.height_range,
            robot.standing_base_height,
            robot.crouch_range,
            opts,
        )
    }

    /// Cells of `window` (clipped to the room) admissible in `region`, table heights in
    /// `table_range`, crouches in `crouch_range` below `standing_z`.
    pub fn new(
        region: &BaseRegion,
        window: Rect2,
        table_range: [f64; 2],
        standing_z: f64,
        crouch_range: [f64; 2],
        opts: &BaseGridOptions,
    ) -> Result<BaseGrid, PlacementError> {
        opts.validate()?;
        let lo = window.min.sup(&region.room.min);
        let hi = window.max.inf(&region.room.max);
        let step = opts.step;
        let (nx, ny) = if hi.x > lo.x && hi.y > lo.y {
            (
                ((hi.x - lo.x) / step).ceil() as usize,
                ((hi.y - lo.y) / step).ceil() as usize,
            )
        } else {
            (0, 0)
        };
        if nx > u16::MAX as usize || ny > u16::MAX as usize {
            return Err(PlacementError::options(
                "grid.step",
                format!("{nx} × {ny} cells is too many"),
            ));
        }
        let n_yaw = (360.0 / opts.yaw_step_deg).round().max(1.0) as usize;
        let yaws: Vec<f64> = (0..n_yaw)
            .map(|b| {
                let y = (b as f64 * 360.0 / n_yaw as f64).to_radians();
                if y > std::f64::consts::PI {
                    y - std::f64::consts::TAU
                } else {
                    y
                }
            })
            .collect();
        let dh = opts.height_step;
        let levels = |r: [f64; 2]| -> Vec<f64> {
            let n = ((r[1] - r[0]) / dh + 1e-9).floor().max(0.0) as usize + 1;
            (0..n).map(|i| r[0] + i as f64 * dh).collect()
        };
        let table_heights = levels(table_range);
        let crouches = levels(crouch_range);
        let n_rel = table_heights.len() + crouches.len() - 1;
        if table_heights.len() * crouches.len() > 64 {
            return Err(PlacementError::options(
                "grid.height_step",
                format!(
                    "{} table heights × {} crouch levels is more than 64 combinations",
                    table_heights.len(),
                    crouches.len()
                ),
            ));
        }
        // Which (table height, crouch) pairs admit each cell, yaw-major (the votes of one
        // (target, mount, yaw) touch one contiguous block).
        let admit = |c: usize| -> u64 {
            let (b, ix, iy) = (c / (nx * ny), (c / ny) % nx, c % ny);
            let x = lo.x + (ix as f64 + 0.5) * step;
            let y = lo.y + (iy as f64 + 0.5) * step;
            if !region.contains_xy(x, y) {
                return 0;
            }
            let mut mask = 0u64;
            for (i, &h) in table_heights.iter().enumerate() {
                for (j, &crouch) in crouches.iter().enumerate() {
                    let z = standing_z - crouch;
                    let pose = BasePose {
                        x,
                        y,
                        z,
                        yaw: yaws[b],
                    };
                    if region.admits_at(&pose, h) {
                        mask |= 1 << (i * crouches.len() + j);
                    }
                }
            }
            mask
        };
        let masks: Vec<u64> = (0..n_yaw * nx * ny).into_par_iter().map(admit).collect();
        let mut planar_index = vec![NONE; nx * ny * n_yaw];
        let mut planar = Vec::new();
        let mut admitted = Vec::new();
        for (c, &mask) in masks.iter().enumerate() {
            if mask != 0 {
                let (b, ix, iy) = (c / (nx * ny), (c / ny) % nx, c % ny);
                planar_index[c] = planar.len() as u32;
                planar.push([ix as u16, iy as u16, b as u16]);
                admitted.push(mask);
            }
        }
        if planar.len() > (u32::MAX as usize) / n_rel.max(1) / 2 {
            return Err(PlacementError::options("grid.step", "too many base bins"));
        }
        Ok(BaseGrid {
            x0: lo.x,
            y0: lo.y,
            step,
            nx,
            ny,
            yaws,
            table_heights,
            crouches: crouches.clone(),
            standing_z,
            dh,
            inv_step: 1.0 / step,
            inv_dh: 1.0 / dh,
            rel0: standing_z - crouch_range[0] - table_range[0],
            n_rel,
            planar_index,
            planar,
            admitted,
        })
    }

    /// Number of base bins N_B.
    pub fn len(&self) -> usize {
        self.planar.len() * self.n_rel
    }

    pub fn is_empty(&self) -> bool {
        self.planar.is_empty()
    }

    /// Number of admissible planar cells (x, y, ψ).
    pub fn planar_len(&self) -> usize {
        self.planar.len()
    }

    pub fn n_yaw(&self) -> usize {
        self.yaws.len()
    }

    /// Compact planar index of cell (ix, iy) at yaw bin b.
    #[inline]
    pub fn planar_at(&self, ix: usize, iy: usize, b: usize) -> u32 {
        self.planar_index[(b * self.nx + ix) * self.ny + iy]
    }

    /// Cell (ix, iy) of a floor point, None outside the window.
    #[inline]
    pub fn xy_cell(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let fx = (x - self.x0) * self.inv_step;
        let fy = (y - self.y0) * self.inv_step;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (ix, iy) = (fx as usize, fy as usize);
        (ix < self.nx && iy < self.ny).then_some((ix, iy))
    }

    /// Relative-height bin of r (nearest), None outside the range.
    #[inline]
    pub fn rel_bin(&self, r: f64) -> Option<usize> {
        let f = (self.rel0 - r) * self.inv_dh + 0.5;
        if f.is_nan() || f < 0.0 {
            return None;
        }
        let k = f as usize;
        (k < self.n_rel).then_some(k)
    }

    /// r_k.
    pub fn rel_height(&self, k: usize) -> f64 {
        self.rel0 - k as f64 * self.dh
    }

    /// (planar, k) of base bin m.
    #[inline]
    pub fn split(&self, m: usize) -> (usize, usize) {
        (m / self.n_rel, m % self.n_rel)
    }

    /// Base bin of (planar, k).
    #[inline]
    pub fn join(&self, planar: usize, k: usize) -> usize {
        planar * self.n_rel + k
    }

    /// (x, y, ψ) of a planar cell's centre.
    pub fn planar_pose(&self, p: usize) -> (f64, f64, f64) {
        let [ix, iy, b] = self.planar[p];
        (
            self.x0 + (ix as f64 + 0.5) * self.step,
            self.y0 + (iy as f64 + 0.5) * self.step,
            self.yaws[b as usize],
        )
    }

    /// (ix, iy, b) of a planar cell.
    pub fn planar_cell(&self, p: usize) -> [u16; 3] {
        self.planar[p]
    }

    /// Relative-height bins for table-height index i: one per crouch level (k = i + j).
    pub fn rel_bins_for_table(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.crouches
            .iter()
            .enumerate()
            .map(move |(j, &c)| (i + j, self.standing_z - c))
    }

    /// The base pose of base bin m at table height `h` (z = r_k + h).
    pub fn base_pose(&self, m: usize, h: f64) -> BasePose {
        let (p, k) = self.split(m);
        let (x, y, yaw) = self.planar_pose(p);
        BasePose {
            x,
            y,
            z: self.rel_height(k) + h,
            yaw,
        }
    }

    /// Whether S_B admits base bin m with the table at height index `i` (the bin's relative height
    /// must be one of that table height's crouch levels).
    #[inline]
    pub fn admits(&self, m: usize, i: usize) -> bool {
        let (p, k) = self.split(m);
        let Some(j) = k.checked_sub(i) else {
            return false;
        };
        j < self.crouches.len() && self.admitted[p] >> (i * self.crouches.len() + j) & 1 == 1
    }

    /// Planar poses (x, y, ψ) of the cells S_B admits standing (the first crouch level) with the
    /// table at height index `i`.
    pub fn standing_cells(&self, i: usize) -> Vec<(f64, f64, f64)> {
        let bit = i * self.crouches.len();
        (0..self.planar.len())
            .filter(|&p| self.admitted[p] >> bit & 1 == 1)
            .map(|p| self.planar_pose(p))
            .collect()
    }

    /// The window's floor rectangle.
    pub fn window(&self) -> Rect2 {
        Rect2 {
            min: Vector2::new(self.x0, self.y0),
            max: Vector2::new(
                self.x0 + self.nx as f64 * self.step,
                self.y0 + self.ny as f64 * self.step,
            ),
        }
    }
}
