//! Approach directions: a near-uniform, mirror-symmetric lattice on the unit sphere and an exact,
//! constant-time nearest-lattice-point lookup.
//!
//! # Lattice
//! A Fibonacci lattice whose polar axis is the base **y** axis (the normal of the robot's mirror
//! plane), made symmetric under the reflection S = diag(1, -1, 1):
//! - a ring of `n_e ≈ √(π n)` points on the equator y = 0 (the x–z plane; point `M` is +x), which
//!   S leaves in place, and
//! - two polar caps `|y| ≥ h0 = n_e / n` of `M = (n − n_e) / 2` points each: a golden-angle
//!   Fibonacci spiral on the left cap (y > 0), its phase chosen to keep the cap's points away from
//!   the ring, and its mirror image on the right cap.
//!
//! Each point owns the same area `4π / n` (equal-area bands). The symmetry makes the left map
//! exactly reusable for the right arm: S maps lattice point `k` to lattice point
//! [`DirectionLattice::mirror`]`(k)`, so mirrored bins are bins (see `capmap::mirror`).
//!
//! Index layout: `[0, M)` left cap from the +y pole outwards, `[M, M + n_e)` equator ring,
//! `[M + n_e, n)` right cap (`M + n_e + i` is the mirror of `i`).
//!
//! # Lookup
//! The sphere is covered by a cube map (6 faces × G × G cells). For every cell we precompute, by a
//! conservative angular bound, every lattice point that can be nearest to some direction in the
//! cell (typically 1–4). [`DirectionLattice::nearest`] picks the cell and returns the exact
//! nearest among its candidates (largest dot product, ties to the lower index) — the same answer
//! as a brute-force scan, which the tests check.

use nalgebra::Vector3;

/// Near-uniform mirror-symmetric direction lattice with an exact O(1) nearest lookup.
#[derive(Debug, Clone)]
pub struct DirectionLattice {
    dirs: Vec<Vector3<f64>>,
    mirror: Vec<u16>,
    /// Cube-map resolution per face.
    g: usize,
    /// CSR candidate lists per cube-map cell.
    cell_start: Vec<u32>,
    cell_cands: Vec<u16>,
}

/// Number of equator points for `n` lattice points: nearest integer to √(π n) with the parity of
/// `n` (so the two caps have equal size), at most `n`.
fn equator_count(n: usize) -> usize {
    let x = (std::f64::consts::PI * n as f64).sqrt();
    let r = x.round() as usize;
    let e = if r % 2 == n % 2 {
        r
    } else if (r as f64) < x {
        r + 1
    } else {
        r.saturating_sub(1)
    };
    e.min(n).max(if n % 2 == 1 { 1 } else { 0 })
}

/// Cube face of a direction: 0..6 = +x, -x, +y, -y, +z, -z, and the face coordinates in [-1, 1].
#[inline(always)]
fn face_coords(u: &Vector3<f64>) -> (usize, f64, f64) {
    let (ax, ay, az) = (u.x.abs(), u.y.abs(), u.z.abs());
    if ax >= ay && ax >= az {
        let f = if u.x >= 0.0 { 0 } else { 1 };
        (f, u.y / ax, u.z / ax)
    } else if ay >= az {
        let f = if u.y >= 0.0 { 2 } else { 3 };
        (f, u.x / ay, u.z / ay)
    } else {
        let f = if u.z >= 0.0 { 4 } else { 5 };
        (f, u.x / az, u.y / az)
    }
}

/// Direction of face point (s, t) of `face` (not normalized).
fn face_point(face: usize, s: f64, t: f64) -> Vector3<f64> {
    match face {
        0 => Vector3::new(1.0, s, t),
        1 => Vector3::new(-1.0, s, t),
        2 => Vector3::new(s, 1.0, t),
        3 => Vector3::new(s, -1.0, t),
        4 => Vector3::new(s, t, 1.0),
        _ => Vector3::new(s, t, -1.0),
    }
}

#[inline(always)]
fn cell_of(g: usize, s: f64) -> usize {
    // s in [-1, 1]; NaN-safe clamp through `as` (NaN -> 0).
    let c = ((s + 1.0) * 0.5 * g as f64) as usize;
    c.min(g - 1)
}

fn angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    // atan2 form: accurate for small and large angles.
    a.cross(b).norm().atan2(a.dot(b))
}

/// Centre direction of cube-map cell (`face`, `a`, `b`) of a `g` × `g` face grid and its
/// angular radius (a convex spherical quadrilateral: the farthest point is a corner), padded for
/// rounding in `face_coords`.
fn cell_cone(face: usize, a: usize, b: usize, g: usize) -> (Vector3<f64>, f64) {
    let s0 = -1.0 + 2.0 * a as f64 / g as f64;
    let s1 = -1.0 + 2.0 * (a + 1) as f64 / g as f64;
    let t0 = -1.0 + 2.0 * b as f64 / g as f64;
    let t1 = -1.0 + 2.0 * (b + 1) as f64 / g as f64;
    let c = face_point(face, (s0 + s1) / 2.0, (t0 + t1) / 2.0).normalize();
    let r = [(s0, t0), (s0, t1), (s1, t0), (s1, t1)]
        .iter()
        .map(|&(s, t)| angle(&c, &face_point(face, s, t).normalize()))
        .fold(0.0, f64::max)
        + 1e-9;
    (c, r)
}

/// Slack of the dot-product prefilter of [`candidates`]: far above the rounding of a dot product
/// of unit vectors (1e-16), so the prefilter only spares `angle` calls, never changes a list.
const PREFILTER_SLACK: f64 = 1e-6;

/// Append to `out` the points `j` that can be nearest to a direction within angle `r` of the unit
/// `c`: angle(c, d_j) − r ≤ angle(u, d_j) ≤ angle(u, d_best) ≤ angle(c, d_best) + r, so those with
/// angle(c, d_j) ≤ best + 2r (+1e-9). The angles (atan2, exact) are taken only for points whose dot
/// product with `c` could pass (cosine is decreasing on [0, π]).
fn candidates(
    dirs: &[Vector3<f64>],
    c: &Vector3<f64>,
    r: f64,
    out: &mut Vec<u16>,
    dots: &mut Vec<f64>,
) {
    dots.clear();
    dots.extend(dirs.iter().map(|d| c.dot(d)));
    let top = dots.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let best = dirs
        .iter()
        .zip(dots.iter())
        .filter(|(_, &x)| x >= top - PREFILTER_SLACK)
        .map(|(d, _)| angle(c, d))
        .fold(f64::INFINITY, f64::min);
    let limit = best + 2.0 * r + 1e-9;
    let floor = if limit >= std::f64::consts::PI {
        f64::NEG_INFINITY
    } else {
        limit.cos() - PREFILTER_SLACK
    };
    for (j, (d, &x)) in dirs.iter().zip(dots.iter()).enumerate() {
        if x >= floor && angle(c, d) <= limit {
            out.push(j as u16);
        }
    }
}

impl DirectionLattice {
    /// The lattice of `n` directions (`1 ≤ n ≤ 65535`).
    ///
    /// ```
    /// use trocar::capmap::DirectionLattice;
    /// let l = DirectionLattice::new(100);
    /// assert_eq!(l.len(), 100);
    /// // +x (forward) is a lattice point, and the lattice is mirror-symmetric in y.
    /// let k = l.nearest(&nalgebra::Vector3::x());
    /// assert!((l.direction(k) - nalgebra::Vector3::x()).norm() < 1e-12);
    /// let d = l.direction(7);
    /// let m = l.direction(l.mirror(7));
    /// assert!((m - nalgebra::Vector3::new(d.x, -d.y, d.z)).norm() < 1e-12);
    /// ```
    pub fn new(n: usize) -> DirectionLattice {
        assert!(
            (1..=u16::MAX as usize).contains(&n),
            "direction count must be in 1..=65535"
        );
        let ne = equator_count(n);
        let m = (n - ne) / 2;
        let h0 = ne as f64 / n as f64;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let polar = |h: f64, phi: f64| {
            let r = (1.0 - h * h).max(0.0).sqrt();
            Vector3::new(r * phi.cos(), h, r * phi.sin())
        };
        let make = |phase: f64| {
            let mut dirs = Vec::with_capacity(n);
            for i in 0..m {
                let h = 1.0 - (1.0 - h0) * (i as f64 + 0.5) / m as f64;
                dirs.push(polar(h, phase + golden * i as f64));
            }
            for j in 0..ne {
                let a = std::f64::consts::TAU * j as f64 / ne as f64;
                // Exact +x for j = 0; y exactly 0 so the ring is its own mirror image.
                dirs.push(Vector3::new(a.cos(), 0.0, a.sin()));
            }
            for i in 0..m {
                let d = dirs[i];
                dirs.push(Vector3::new(d.x, -d.y, d.z));
            }
            dirs
        };
        // The spiral's phase that keeps the cap points farthest from the ring (deterministic
        // search over one ring step): the closest pairs of this lattice straddle the cap border.
        let min_dot_gap = |dirs: &[Vector3<f64>]| {
            let mut worst = f64::NEG_INFINITY;
            for i in 0..dirs.len() {
                for j in i + 1..dirs.len() {
                    worst = worst.max(dirs[i].dot(&dirs[j]));
                }
            }
            worst
        };
        let steps = if n <= 1024 { 32 } else { 1 };
        let ring = std::f64::consts::TAU / ne.max(1) as f64;
        let phase = (0..steps)
            .map(|k| {
                let p = ring * k as f64 / steps as f64;
                (p, min_dot_gap(&make(p)))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map_or(0.0, |x| x.0);
        let dirs = make(phase);
        let mut mirror = vec![0u16; n];
        for i in 0..m {
            mirror[i] = (m + ne + i) as u16;
            mirror[m + ne + i] = i as u16;
        }
        for (j, slot) in mirror.iter_mut().enumerate().skip(m).take(ne) {
            *slot = j as u16;
        }
        let mut lat = DirectionLattice {
            dirs,
            mirror,
            g: 1,
            cell_start: Vec::new(),
            cell_cands: Vec::new(),
        };
        lat.build_lookup();
        lat
    }

    fn build_lookup(&mut self) {
        let n = self.dirs.len();
        // About 16 cells per lattice cell: candidate lists of 1–4 points.
        let g = ((4.0 * (n as f64).sqrt()).ceil() as usize).clamp(4, 512);
        let mut start = Vec::with_capacity(6 * g * g + 1);
        let mut cands: Vec<u16> = Vec::new();
        let mut dots = Vec::with_capacity(n);
        start.push(0u32);
        for face in 0..6 {
            for a in 0..g {
                for b in 0..g {
                    let (c, r) = cell_cone(face, a, b, g);
                    candidates(&self.dirs, &c, r, &mut cands, &mut dots);
                    start.push(cands.len() as u32);
                }
            }
        }
        self.g = g;
        self.cell_start = start;
        self.cell_cands = cands;
    }

    /// Number of directions.
    pub fn len(&self) -> usize {
        self.dirs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.dirs.is_empty()
    }

    /// Unit direction of lattice point `k`.
    #[inline]
    pub fn direction(&self, k: usize) -> Vector3<f64> {
        self.dirs[k]
    }

    /// All lattice directions, by index.
    pub fn directions(&self) -> &[Vector3<f64>] {
        &self.dirs
    }

    /// Index of the lattice point S·d_k (S = diag(1, -1, 1)).
    #[inline]
    pub fn mirror(&self, k: usize) -> usize {
        self.mirror[k] as usize
    }

    /// Index of the lattice point nearest to `u` (any non-zero vector; it need not be unit):
    /// the largest `u · d_k`, ties to the lower index. Exact — equal to [`Self::nearest_brute_force`].
    #[inline]
    pub fn nearest(&self, u: &Vector3<f64>) -> usize {
        let (face, s, t) = face_coords(u);
        let cell = (face * self.g + cell_of(self.g, s)) * self.g + cell_of(self.g, t);
        let (a, b) = (
            self.cell_start[cell] as usize,
            self.cell_start[cell + 1] as usize,
        );
        let cands = &self.cell_cands[a..b];
        let mut best = cands[0] as usize;
        let mut best_dot = u.dot(&self.dirs[best]);
        for &c in &cands[1..] {
            let d = u.dot(&self.dirs[c as usize]);
            if d > best_dot {
                best_dot = d;
                best = c as usize;
            }
        }
        best
    }

    /// Reference implementation of [`Self::nearest`]: scan all points.
    pub fn nearest_brute_force(&self, u: &Vector3<f64>) -> usize {
        let mut best = 0;
        let mut best_dot = f64::NEG_INFINITY;
        for (k, d) in self.dirs.iter().enumerate() {
            let x = u.dot(d);
            if x > best_dot {
                best_dot = x;
                best = k;
            }
        }
        best
    }

    /// Cube-map cells and the largest candidate list (for diagnostics).
    pub fn lookup_stats(&self) -> (usize, usize) {
        let max = self
            .cell_start
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .max()
            .unwrap_or(0);
        (self.cell_start.len() - 1, max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equator_count_has_the_parity_of_n() {
        for n in 1..300 {
            let e = equator_count(n);
            assert_eq!(e % 2, n % 2, "n = {n}");
            assert!(e <= n);
        }
        assert_eq!(equator_count(100), 18);
    }

    /// The lookup's candidate lists are those of taking every point's angle (the construction
    /// before the dot-product prefilter), entry for entry.
    #[test]
    fn prefiltered_lookup_equals_the_plain_one() {
        for n in [1, 2, 7, 12, 50, 100, 200, 400] {
            let l = DirectionLattice::new(n);
            let g = l.g;
            let (mut start, mut cands) = (vec![0u32], Vec::new());
            for face in 0..6 {
                for a in 0..g {
                    for b in 0..g {
                        let (c, r) = cell_cone(face, a, b, g);
                        let dist: Vec<f64> = l.dirs.iter().map(|d| angle(&c, d)).collect();
                        let best = dist.iter().copied().fold(f64::INFINITY, f64::min);
                        for (j, &dj) in dist.iter().enumerate() {
                            if dj <= best + 2.0 * r + 1e-9 {
                                cands.push(j as u16);
                            }
                        }
                        start.push(cands.len() as u32);
                    }
                }
            }
            assert_eq!(l.cell_start, start, "n = {n}");
            assert_eq!(l.cell_cands, cands, "n = {n}");
        }
    }

    #[test]
    fn lattice_points_are_unit_and_distinct() {
        for n in [1, 2, 3, 5, 20, 100, 257] {
            let l = DirectionLattice::new(n);
            for (k, d) in l.directions().iter().enumerate() {
                assert!((d.norm() - 1.0).abs() < 1e-12);
                assert_eq!(
                    l.nearest(d),
                    k,
                    "n = {n}: lattice point {k} is its own nearest"
                );
                assert_eq!(l.mirror(l.mirror(k)), k);
            }
        }
    }
}
