//! Cone task space of a port (reference Sec. IV-C): apex at the RCM, unit axis, span θ (half-angle
//! α = θ/2), depth limits r_min..r_max, and volume V = π tan²α (r_max³ − r_min³) / 3 — the reference's
//! formula, used as is.
//!
//! The reference calls the region a "spherical sector", but its volume formula is that of the cone
//! `{p : r_min ≤ (p − apex)·axis ≤ r_max, |lateral offset| ≤ depth·tan α}` (a right circular cone cut by
//! two planes normal to its axis). So that "uniform in the volume" and V describe the same set, that is
//! the region here: `depth` is measured along the axis (the spherical-sector volume
//! 2π(1 − cos α)(r_max³ − r_min³)/3 is smaller, by 7 % at θ = 30°, 18 % at θ = 50°).
//!
//! Uniform sampling: depth z with density ∝ z² (inverse CDF z = (r_min³ + u(r_max³ − r_min³))^⅓),
//! then a point uniform in the disc of radius z·tan α. Consequently the angle β from the axis is
//! independent of z with P(β ≤ b) = tan²b / tan²α, and the azimuth is uniform — the cells of
//! [`uniformity_chi2`].
//!
//! ```
//! use nalgebra::Vector3;
//! use trocar::task::cone::Cone;
//! let cone = Cone::new(Vector3::zeros(), Vector3::new(0.0, 0.0, -1.0), 30f64.to_radians(), 0.10, 0.20).unwrap();
//! let v = std::f64::consts::PI * (15f64.to_radians().tan()).powi(2) * (0.2f64.powi(3) - 0.1f64.powi(3)) / 3.0;
//! assert!((cone.volume() - v).abs() < 1e-15);
//! let pts = cone.sample_points(1000, 42);
//! assert!(pts.iter().all(|p| cone.contains(p)));
//! assert_eq!(pts, cone.sample_points(1000, 42)); // deterministic for a seed
//! assert!(Cone::new(Vector3::zeros(), Vector3::z(), 180f64.to_radians(), 0.1, 0.2).is_err());
//! ```

use super::{perpendicular_basis, TaskError};
use nalgebra::{Isometry3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use std::f64::consts::{PI, TAU};

/// The reference volume formula V = π tan²(θ/2) (r_max³ − r_min³) / 3 (m³ for metres).
pub(crate) fn cone_volume(span: f64, r_min: f64, r_max: f64) -> f64 {
    PI * (span / 2.0).tan().powi(2) * (r_max.powi(3) - r_min.powi(3)) / 3.0
}

/// A cone task space. All quantities in one frame (named by whoever holds it: table or world).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cone {
    /// The apex: the RCM point.
    pub apex: Vector3<f64>,
    pub axis: Unit<Vector3<f64>>,
    /// α = θ/2 (rad).
    pub half_angle: f64,
    /// Depth limits along the axis (m).
    pub r_min: f64,
    pub r_max: f64,
}

impl Cone {
    /// Check and build: finite values, non-zero axis, 0 < span < π, 0 ≤ r_min < r_max.
    pub fn new(
        apex: Vector3<f64>,
        axis: Vector3<f64>,
        span: f64,
        r_min: f64,
        r_max: f64,
    ) -> Result<Cone, TaskError> {
        if !apex.iter().all(|v| v.is_finite()) {
            return Err(TaskError::param(
                "apex",
                format!("must be finite, got {:?}", apex.as_slice()),
            ));
        }
        if !axis.iter().all(|v| v.is_finite()) || axis.norm() < 1e-12 {
            return Err(TaskError::param(
                "axis",
                format!(
                    "must be a finite non-zero vector, got {:?}",
                    axis.as_slice()
                ),
            ));
        }
        if !(span.is_finite() && span > 0.0 && span < PI) {
            return Err(TaskError::param(
                "span",
                format!("must be within (0°, 180°), got {}°", span.to_degrees()),
            ));
        }
        if !(r_min.is_finite() && r_min >= 0.0) {
            return Err(TaskError::param(
                "r_min",
                format!("must be a finite number >= 0, got {r_min}"),
            ));
        }
        if !(r_max.is_finite() && r_max > r_min) {
            return Err(TaskError::param(
                "r_max",
                format!("must be finite and greater than r_min ({r_min}), got {r_max}"),
            ));
        }
        Ok(Cone {
            apex,
            axis: Unit::new_normalize(axis),
            half_angle: span / 2.0,
            r_min,
            r_max,
        })
    }

    /// θ = 2α (rad).
    pub fn span(&self) -> f64 {
        2.0 * self.half_angle
    }

    /// V (m³), reference formula.
    pub fn volume(&self) -> f64 {
        cone_volume(self.span(), self.r_min, self.r_max)
    }

    /// Smallest and largest distance of a cone point from the apex: `[r_min, r_max / cos α]`.
    pub(crate) fn distance_range(&self) -> [f64; 2] {
        [self.r_min, self.r_max / self.half_angle.cos()]
    }

    /// `(depth along the axis, angle from the axis, azimuth)` of a point.
    pub fn coordinates(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        let v = p - self.apex;
        let z = v.dot(&self.axis);
        let lateral = v - self.axis.into_inner() * z;
        let (m1, m2) = perpendicular_basis(&self.axis);
        let azimuth = lateral.dot(&m2).atan2(lateral.dot(&m1)).rem_euclid(TAU);
        (z, lateral.norm().atan2(z), azimuth)
    }

    /// Whether `p` is in the cone (with 1e-12 m slack).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        let v = p - self.apex;
        let z = v.dot(&self.axis);
        let lateral = (v - self.axis.into_inner() * z).norm();
        const SLACK: f64 = 1e-12;
        z >= self.r_min - SLACK
            && z <= self.r_max + SLACK
            && lateral <= z * self.half_angle.tan() + SLACK
    }

    /// One point uniform in the volume.
    pub fn sample_point<R: Rng + ?Sized>(&self, rng: &mut R) -> Vector3<f64> {
        let (a3, b3) = (self.r_min.powi(3), self.r_max.powi(3));
        let z = (a3 + rng.random::<f64>() * (b3 - a3))
            .cbrt()
            .clamp(self.r_min, self.r_max);
        let rho = z * self.half_angle.tan() * rng.random::<f64>().sqrt();
        let az = TAU * rng.random::<f64>();
        let (m1, m2) = perpendicular_basis(&self.axis);
        self.apex + self.axis.into_inner() * z + (m1 * az.cos() + m2 * az.sin()) * rho
    }

    /// `n` points uniform in the volume, deterministic for `seed` (xoshiro256++).
    pub fn sample_points(&self, n: usize, seed: u64) -> Vec<Vector3<f64>> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n).map(|_| self.sample_point(&mut rng)).collect()
    }

    /// The same cone seen from another frame: `other_from_this` maps this cone's frame to the other.
    pub fn transformed(&self, other_from_this: &Isometry3<f64>) -> Cone {
        Cone {
            apex: other_from_this.transform_point(&self.apex.into()).coords,
            axis: Unit::new_normalize(other_from_this.rotation * self.axis.into_inner()),
            ..*self
        }
    }
}

/// A χ² goodness-of-fit statistic over equal-probability cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chi2 {
    pub statistic: f64,
    pub dof: usize,
    /// Upper-tail probability (Wilson–Hilferty approximation, good to ~1e-3 for dof ≥ 3).
    pub p_value: f64,
}

impl Chi2 {
    /// χ² of observed counts against equal expected counts.
    pub fn equal_cells(counts: &[usize]) -> Chi2 {
        let n: usize = counts.iter().sum();
        let expected = n as f64 / counts.len() as f64;
        let statistic = counts
            .iter()
            .map(|&c| (c as f64 - expected).powi(2) / expected)
            .sum();
        let dof = counts.len().saturating_sub(1);
        Chi2 {
            statistic,
            dof,
            p_value: chi2_upper_tail(statistic, dof),
        }
    }
}

/// χ² tests of points against uniformity in a cone: depth shells, angular rings, azimuth sectors and
/// the joint shell × ring table, each with equal expected counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uniformity {
    pub depth_shells: Chi2,
    pub angular_rings: Chi2,
    pub azimuth_sectors: Chi2,
    pub shells_by_rings: Chi2,
    /// Points outside the cone (counted nowhere; should be 0).
    pub outside: usize,
}

/// χ² uniformity report for `points` in `cone` with `shells` depth shells, `rings` angular rings and
/// `sectors` azimuth sectors (each at least 2).
pub fn uniformity_chi2(
    cone: &Cone,
    points: &[Vector3<f64>],
    shells: usize,
    rings: usize,
    sectors: usize,
) -> Uniformity {
    let (shells, rings, sectors) = (shells.max(2), rings.max(2), sectors.max(2));
    let (a3, b3) = (cone.r_min.powi(3), cone.r_max.powi(3));
    let t2 = cone.half_angle.tan().powi(2);
    let mut depth = vec![0; shells];
    let mut ring = vec![0; rings];
    let mut sector = vec![0; sectors];
    let mut joint = vec![0; shells * rings];
    let mut outside = 0;
    let bin = |u: f64, k: usize| ((u * k as f64).floor() as usize).min(k - 1);
    for p in points {
        if !cone.contains(p) {
            outside += 1;
            continue;
        }
        let (z, beta, az) = cone.coordinates(p);
        // CDFs: depth (z³ − a³)/(b³ − a³); angle tan²β / tan²α; azimuth az/2π.
        let i = bin(((z.powi(3) - a3) / (b3 - a3)).clamp(0.0, 1.0), shells);
        let j = bin((beta.tan().powi(2) / t2).clamp(0.0, 1.0), rings);
        let k = bin(az / TAU, sectors);
        depth[i] += 1;
        ring[j] += 1;
        sector[k] += 1;
        joint[i * rings + j] += 1;
    }
    Uniformity {
        depth_shells: Chi2::equal_cells(&depth),
        angular_rings: Chi2::equal_cells(&ring),
        azimuth_sectors: Chi2::equal_cells(&sector),
        shells_by_rings: Chi2::equal_cells(&joint),
        outside,
    }
}

/// P(X ≥ x) for X ~ χ²(dof), Wilson–Hilferty cube-root normal approximation.
pub(crate) fn chi2_upper_tail(x: f64, dof: usize) -> f64 {
    if dof == 0 {
        return if x > 0.0 { 0.0 } else { 1.0 };
    }
    let k = dof as f64;
    let h = 2.0 / (9.0 * k);
    let z = ((x / k).cbrt() - (1.0 - h)) / h.sqrt();
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

/// Complementary error function: the Chebyshev fit `erfcc` of Numerical Recipes, fractional error < 1.2e-7.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erfc_matches_known_values() {
        // erfc(0) = 1, erfc(1) = 0.157299207, erfc(-1) = 1.842700793, erfc(2) = 0.004677735
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-7);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 1e-7);
        assert!((erfc(2.0) - 0.004_677_735).abs() < 1e-8);
    }

    #[test]
    fn chi2_tail_matches_tables() {
        // Critical values at p = 0.05 and 0.001 (standard tables).
        assert!((chi2_upper_tail(16.919, 9) - 0.05).abs() < 2e-3);
        assert!((chi2_upper_tail(27.877, 9) - 0.001).abs() < 3e-4);
        assert!((chi2_upper_tail(36.415, 24) - 0.05).abs() < 2e-3);
    }

    #[test]
    fn coordinates_of_axis_points() {
        let c = Cone::new(
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, -2.0),
            0.5,
            0.1,
            0.3,
        )
        .unwrap();
        let (z, beta, _) = c.coordinates(&Vector3::new(1.0, 0.0, -0.2));
        assert!((z - 0.2).abs() < 1e-15 && beta.abs() < 1e-15);
        assert!(c.contains(&Vector3::new(1.0, 0.0, -0.2)));
        assert!(!c.contains(&Vector3::new(1.0, 0.0, 0.2)));
        assert!(!c.contains(&Vector3::new(1.2, 0.0, -0.2)));
    }
}
