//! Fast `sin_cos` for joint angles: Cody–Waite reduction to [-π/4, π/4] and the fdlibm kernel
//! polynomials. About 1 ulp; several times faster than two libm calls, which dominate FK otherwise.
// The fdlibm constants are quoted at their published precision.
#![allow(clippy::excessive_precision)]

const PIO2_HI: f64 = 1.570_796_326_734_125_614_17; // first 33 bits of π/2
const PIO2_LO: f64 = 6.077_100_506_506_192_249_32e-11; // π/2 - PIO2_HI

const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `(sin x, cos x)` for |x| < 1e5 (joint angles); falls back to libm beyond.
///
/// ```
/// let (s, c) = trocar::kinematics::sin_cos(1.0);
/// assert!((s - 1f64.sin()).abs() < 1e-15 && (c - 1f64.cos()).abs() < 1e-15);
/// ```
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if !in_range(x) {
        return x.sin_cos();
    }
    kernel(x)
}

/// `sin_cos` of up to [`LANES`] angles at once: one branch-free loop the compiler turns into
/// SIMD (two lanes on baseline x86-64), then a libm fix-up only for lanes out of range.
///
/// ```
/// let x = [0.3, -2.0, 7.5, 0.0, 1e6, -0.1, 3.0, 1.0];
/// let (s, c) = trocar::kinematics::trig::sin_cos_lanes(&x);
/// for i in 0..8 {
///     assert!((s[i] - x[i].sin()).abs() < 1e-15 && (c[i] - x[i].cos()).abs() < 1e-15);
/// }
/// ```
#[inline(always)]
pub fn sin_cos_lanes(x: &[f64; LANES]) -> ([f64; LANES], [f64; LANES]) {
    let mut s = [0.0; LANES];
    let mut c = [0.0; LANES];
    for i in 0..LANES {
        (s[i], c[i]) = kernel(x[i]);
    }
    if !x.iter().all(|&v| in_range(v)) {
        for i in 0..LANES {
            if !in_range(x[i]) {
                (s[i], c[i]) = x[i].sin_cos();
            }
        }
    }
    (s, c)
}

/// Angles per [`sin_cos_lanes`] call.
pub const LANES: usize = 8;

/// The range the reduction is exact for (false for NaN).
#[inline(always)]
fn in_range(x: f64) -> bool {
    x.abs() < 1e5
}

/// The reduction and polynomials, with no branch and no float-to-int conversion (so that it
/// vectorises); meaningless outside [`in_range`].
#[inline(always)]
fn kernel(x: f64) -> (f64, f64) {
    // Round to nearest with the 1.5·2⁵² trick: `f64::round` is a libm call on baseline x86-64.
    // The low mantissa bits of `t` then hold the quadrant k as a two's-complement integer.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let t = x * std::f64::consts::FRAC_2_PI + SHIFT;
    let k = t - SHIFT;
    let y = (x - k * PIO2_HI) - k * PIO2_LO;
    let z = y * y;
    let s = y + y * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let r = z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6)))));
    let c = w + (((1.0 - w) - hz) + r);
    // Quadrant fix-up without branches (random joint angles would mispredict them):
    // odd quadrants swap to (c, -s), quadrants 2 and 3 negate both.
    let q = t.to_bits();
    let odd = 0u64.wrapping_sub(q & 1);
    let neg = (q & 2) << 62;
    let (sb, cb, msb) = (s.to_bits(), c.to_bits(), (-s).to_bits());
    let first = (sb & !odd) | (cb & odd);
    let second = (cb & !odd) | (msb & odd);
    (f64::from_bits(first ^ neg), f64::from_bits(second ^ neg))
}

#[cfg(test)]
mod tests {
    use super::sin_cos;

    #[test]
    fn agrees_with_libm() {
        let mut worst: f64 = 0.0;
        let n = 200_000;
        for i in 0..=n {
            let x = -20.0 + 40.0 * i as f64 / n as f64;
            let (s, c) = sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        for x in [
            0.0,
            -0.0,
            std::f64::consts::FRAC_PI_4,
            std::f64::consts::PI,
            1e-300,
            3e5,
            f64::NAN,
        ] {
            let (s, c) = sin_cos(x);
            assert!(
                (s - x.sin()).abs() < 1e-15 || (s.is_nan() && x.is_nan()),
                "{x}"
            );
            assert!(
                (c - x.cos()).abs() < 1e-15 || (c.is_nan() && x.is_nan()),
                "{x}"
            );
        }
        assert!(worst < 5e-16, "worst {worst:e}");
    }
}
