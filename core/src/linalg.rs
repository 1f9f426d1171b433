//! Small dense linear algebra for the arms' normal equations: one size bound and one Cholesky
//! factorization, shared by the IK solvers ([`crate::kinematics::ik`]) and the capability-map
//! build's steps into bins.
//!
//! Matrices are fixed-size arrays whose leading `n × n` block is used, so nothing allocates in a
//! solve loop. The factor keeps the reciprocals of its diagonal: the solves multiply rather than
//! divide. The routines are `#[inline(always)]`, so a caller with a literal `n` gets them
//! unrolled for that size.

/// Largest arm handled (joints of an arm; unknowns of a solve).
pub const MAX_DOF: usize = 12;

/// A square matrix of up to [`MAX_DOF`] rows (the leading `n × n` block is used).
pub(crate) type Square = [[f64; MAX_DOF]; MAX_DOF];

/// The Cholesky factor A = L Lᵀ of the symmetric positive definite leading `n × n` block of `a`,
/// in place: only the lower triangle is read, and it becomes L; `inv` receives the reciprocals
/// of L's diagonal. False when A is not positive definite (a pivot at or below 1e-300).
#[inline(always)]
#[allow(clippy::needless_range_loop)] // Cholesky reads best with indices
pub(crate) fn cholesky<const N: usize>(
    a: &mut [[f64; N]; N],
    inv: &mut [f64; N],
    n: usize,
) -> bool {
    for c in 0..n {
        let mut d = a[c][c];
        for k in 0..c {
            d -= a[c][k] * a[c][k];
        }
        if d <= 1e-300 {
            return false;
        }
        let d = d.sqrt();
        let r = 1.0 / d;
        a[c][c] = d;
        inv[c] = r;
        for i in c + 1..n {
            let mut x = a[i][c];
            for k in 0..c {
                x -= a[i][k] * a[c][k];
            }
            a[i][c] = x * r;
        }
    }
    true
}

/// x ← (L Lᵀ)⁻¹ x for the factor `l` of [`cholesky`] (with its diagonal's reciprocals `inv`).
#[inline(always)]
#[allow(clippy::needless_range_loop)]
pub(crate) fn substitute<const N: usize>(
    l: &[[f64; N]; N],
    inv: &[f64; N],
    n: usize,
    x: &mut [f64; N],
) {
    for i in 0..n {
        let mut v = x[i];
        for k in 0..i {
            v -= l[i][k] * x[k];
        }
        x[i] = v * inv[i];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in i + 1..n {
            v -= l[k][i] * x[k];
        }
        x[i] = v * inv[i];
    }
}

/// Solve A x = b for the symmetric positive definite leading `n × n` block of `a` (destroyed:
/// it holds the factor after), `b` becoming x. False when A is not positive definite or x is not
/// finite.
#[inline(always)]
pub(crate) fn solve_spd<const N: usize>(a: &mut [[f64; N]; N], b: &mut [f64; N], n: usize) -> bool {
    let mut inv = [0.0; N];
    if !cholesky(a, &mut inv, n) {
        return false;
    }
    substitute(a, &inv, n, b);
    b[..n].iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};

    /// Against nalgebra's Cholesky on random SPD systems of every size.
    #[test]
    fn solve_spd_matches_nalgebra() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        for n in 1..=MAX_DOF {
            for _ in 0..20 {
                let m = DMatrix::from_fn(n + 3, n, |_, _| rng.random_range(-1.0..1.0));
                let a = m.transpose() * &m + DMatrix::identity(n, n) * 1e-3;
                let b = DVector::from_fn(n, |_, _| rng.random_range(-1.0..1.0));
                let want = a.clone().cholesky().unwrap().solve(&b);
                let mut fixed: Square = [[0.0; MAX_DOF]; MAX_DOF];
                let mut x = [0.0; MAX_DOF];
                for i in 0..n {
                    x[i] = b[i];
                    for k in 0..n {
                        fixed[i][k] = a[(i, k)];
                    }
                }
                assert!(solve_spd(&mut fixed, &mut x, n));
                for i in 0..n {
                    assert!(
                        (x[i] - want[i]).abs() <= 1e-9 * (1.0 + want[i].abs()),
                        "n {n}"
                    );
                }
            }
        }
    }

    /// Not positive definite: refused, whatever the size of the array.
    #[test]
    fn indefinite_matrices_are_refused() {
        let mut a = [[1.0, 2.0], [2.0, 1.0]];
        assert!(!solve_spd(&mut a, &mut [1.0, 1.0], 2));
        let mut z: Square = [[0.0; MAX_DOF]; MAX_DOF];
        assert!(!solve_spd(&mut z, &mut [1.0; MAX_DOF], 3));
        let mut nan = [[f64::NAN]];
        assert!(!solve_spd(&mut nan, &mut [1.0], 1));
    }
}
