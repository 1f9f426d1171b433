//! Decoding the score matrices (reference eqs. decode_bimanual, opt-result):
//! (m*, n_L*, n_R*) = argmax_{m, n_L, n_R} H^L[m, n_L] + H^R[m, n_R], which separates into
//! max_m (max_n H^L[m, n] + max_n H^R[m, n]).
//!
//! Beyond one humanoid: the humanoids of a procedure share the table, hence its height, and must keep
//! their bodies (or footprints) `robot_spacing` apart. [`choose`] picks, over the table heights, the bins of all
//! humanoids that maximize the summed score subject to the spacing (exact for two humanoids over the
//! top-K bins of each; greedy in humanoid order beyond two).

use super::base_grid::BaseGrid;
use super::vote::ScoreMatrix;
use crate::task::base_region::{BasePose, BaseRegion};

/// The best mounts of one base bin and their summed score.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CellBest {
    pub score: u64,
    pub n_l: u16,
    pub n_r: u16,
}

/// Index and value of the first maximum of a row.
fn argmax(row: &[u32]) -> (usize, u32) {
    let mut best = (0, 0);
    for (i, &v) in row.iter().enumerate() {
        if v > best.1 {
            best = (i, v);
        }
    }
    best
}

/// Per base bin, the best mount of each arm (eq. decode_bimanual without the outer argmax). An arm
/// without a port (`None`) scores 0 and keeps mount `default`.
pub fn best_per_cell(
    hl: Option<&ScoreMatrix>,
    hr: Option<&ScoreMatrix>,
    n_b: usize,
    default: usize,
) -> Vec<CellBest> {
    (0..n_b)
        .map(|m| {
            let (nl, sl) = hl.map_or((default, 0), |h| argmax(h.row(m)));
            let (nr, sr) = hr.map_or((default, 0), |h| argmax(h.row(m)));
            CellBest {
                score: sl as u64 + sr as u64,
                n_l: nl as u16,
                n_r: nr as u16,
            }
        })
        .collect()
}

/// eq. decode_bimanual: (m*, n_L*, n_R*, score); ties go to the lowest m.
///
/// ```
/// use trocar::placement::{decode::decode_bimanual, vote::ScoreMatrix};
/// let hl = ScoreMatrix { n_b: 2, n_ori: 2, data: vec![5, 0, 1, 3] };
/// let hr = ScoreMatrix { n_b: 2, n_ori: 2, data: vec![0, 1, 4, 2] };
/// // m = 0: 5 + 1 = 6; m = 1: 3 + 4 = 7.
/// assert_eq!(decode_bimanual(&hl, &hr), (1, 1, 0, 7));
/// ```
pub fn decode_bimanual(hl: &ScoreMatrix, hr: &ScoreMatrix) -> (usize, usize, usize, u64) {
    assert_eq!(hl.n_b, hr.n_b, "both arms use the same base bins");
    let cells = best_per_cell(Some(hl), Some(hr), hl.n_b, 0);
    let mut best = (0, 0, 0, 0);
    for (m, c) in cells.iter().enumerate() {
        if c.score > best.3 {
            best = (m, c.n_l as usize, c.n_r as usize, c.score);
        }
    }
    best
}

/// One humanoid's decoded bins.
pub struct HumanoidCells<'a> {
    pub grid: &'a BaseGrid,
    pub best: &'a [CellBest],
    /// S_B of the humanoid (its body or footprint keeps the robot spacing).
    pub region: &'a BaseRegion,
}

/// The chosen table height and base bin of every humanoid.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    pub table_index: usize,
    pub table_height: f64,
    /// Base bin m per humanoid.
    pub cells: Vec<usize>,
    pub bases: Vec<BasePose>,
    pub score: u64,
}

/// The best bins of humanoid `h` at table-height index `i`, by score (then bin), at most `k`.
fn top(h: &HumanoidCells, i: usize, table_height: f64, k: usize) -> Vec<(u64, usize, BasePose)> {
    let g = h.grid;
    let mut v: Vec<(u64, usize, BasePose)> = Vec::new();
    for (rel, _) in g.rel_bins_for_table(i) {
        if rel >= g.n_rel {
            continue;
        }
        for p in 0..g.planar_len() {
            let m = g.join(p, rel);
            let s = h.best[m].score;
            if s > 0 && g.admits(m, i) {
                v.push((s, m, g.base_pose(m, table_height)));
            }
        }
    }
    v.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    v.truncate(k);
    v
}

/// The table height and bins maximizing the summed score with footprints `spacing` apart
/// (see the module docs); None when no humanoid has a vote anywhere or no arrangement is clear.
pub fn choose(
    humanoids: &[HumanoidCells],
    table_heights: &[f64],
    spacing: f64,
    top_k: usize,
) -> Option<Choice> {
    let mut best: Option<Choice> = None;
    for (i, &h) in table_heights.iter().enumerate() {
        if let Some(c) = choose_at(humanoids, i, h, spacing, top_k) {
            if best.as_ref().is_none_or(|b| c.score > b.score) {
                best = Some(c);
            }
        }
    }
    best
}

/// [`choose`] at table-height index `i` (height `h`).
pub fn choose_at(
    humanoids: &[HumanoidCells],
    i: usize,
    h: f64,
    spacing: f64,
    top_k: usize,
) -> Option<Choice> {
    let tops: Vec<Vec<(u64, usize, BasePose)>> =
        humanoids.iter().map(|x| top(x, i, h, top_k)).collect();
    if tops.iter().any(std::vec::Vec::is_empty) {
        return None;
    }
    let clear = |a: (usize, &BasePose), b: (usize, &BasePose)| {
        humanoids[a.0]
            .region
            .clear_of(a.1, humanoids[b.0].region, b.1, spacing)
    };
    let pick: Option<(u64, Vec<usize>)> = if tops.len() == 2 {
        let mut pb: Option<(u64, Vec<usize>)> = None;
        for (ia, a) in tops[0].iter().enumerate() {
            if pb.as_ref().is_some_and(|p| a.0 + tops[1][0].0 <= p.0) {
                break;
            }
            for (ib, b) in tops[1].iter().enumerate() {
                let s = a.0 + b.0;
                if pb.as_ref().is_some_and(|p| s <= p.0) {
                    break;
                }
                if clear((0, &a.2), (1, &b.2)) {
                    pb = Some((s, vec![ia, ib]));
                    break;
                }
            }
        }
        pb
    } else {
        // Greedy in humanoid order.
        let mut chosen: Vec<usize> = Vec::new();
        let mut total = 0;
        for (hi, t) in tops.iter().enumerate() {
            let found = t.iter().position(|c| {
                chosen
                    .iter()
                    .enumerate()
                    .all(|(hj, &cj)| clear((hi, &c.2), (hj, &tops[hj][cj].2)))
            });
            match found {
                Some(ci) => {
                    total += t[ci].0;
                    chosen.push(ci);
                }
                None => break,
            }
        }
        (chosen.len() == tops.len()).then_some((total, chosen))
    };
    let (score, idx) = pick?;
    Some(Choice {
        table_index: i,
        table_height: h,
        cells: idx
            .iter()
            .enumerate()
            .map(|(hj, &c)| tops[hj][c].1)
            .collect(),
        bases: idx
            .iter()
            .enumerate()
            .map(|(hj, &c)| tops[hj][c].2)
            .collect(),
        score,
    })
}

/// The best `n` distinct planar cells of a humanoid at table-height index `i`, by score: (m, score).
pub fn best_cells(h: &HumanoidCells, i: usize, n: usize) -> Vec<(usize, u64)> {
    let g = h.grid;
    let mut v: Vec<(usize, u64)> = Vec::new();
    for (rel, _) in g.rel_bins_for_table(i) {
        if rel >= g.n_rel {
            continue;
        }
        for p in 0..g.planar_len() {
            let m = g.join(p, rel);
            if h.best[m].score > 0 && g.admits(m, i) {
                v.push((m, h.best[m].score));
            }
        }
    }
    v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    v.truncate(n);
    v
}
