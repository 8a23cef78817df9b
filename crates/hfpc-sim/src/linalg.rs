//! Small dense solves in place (no allocation): Cholesky of the symmetric positive definite
//! joint-space inertia.

use nalgebra::{DMatrix, DVector};

/// Overwrites the lower triangle of `a` (n×n, symmetric positive definite) with its Cholesky
/// factor L (A = LLᵀ). Returns `false` if `a` is not positive definite (or not finite).
pub(crate) fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    assert_eq!(a.ncols(), n, "square matrix");
    let a = a.as_mut_slice();
    // The arm sizes as constants: the kernel is inlined with n known, its loops unrolled and
    // its index checks proven away (the matrix is 3×3 for the paper arm).
    match n {
        1 => factor(a, 1),
        2 => factor(a, 2),
        3 => factor(a, 3),
        4 => factor(a, 4),
        6 => factor(a, 6),
        7 => factor(a, 7),
        _ => factor(a, n),
    }
}

/// Solves LLᵀx = b in place (`l` from [`cholesky_in_place`]).
pub(crate) fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    let (l, b) = (l.as_slice(), b.as_mut_slice());
    match n {
        1 => solve(l, b, 1),
        2 => solve(l, b, 2),
        3 => solve(l, b, 3),
        4 => solve(l, b, 4),
        6 => solve(l, b, 6),
        7 => solve(l, b, 7),
        _ => solve(l, b, n),
    }
}

/// The factorisation on the column-major storage of an n×n matrix (entry (i, k) at k·n + i):
/// column by column, the diagonal minus the squares of the row so far, then the entries below
/// it, each sum taken in ascending k.
#[inline(always)]
fn factor(a: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[k * n + j] * a[k * n + j];
        }
        if !(d.is_finite() && d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in (j + 1)..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= a[k * n + i] * a[k * n + j];
            }
            a[j * n + i] = s / d;
        }
    }
    true
}

/// Forward substitution Ly = b, then back substitution Lᵀx = y, on column-major storage.
#[inline(always)]
fn solve(l: &[f64], b: &mut [f64], n: usize) {
    let (l, b) = (&l[..n * n], &mut b[..n]);
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_spd_system() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, -0.5, 1.0, 3.0, 0.2, -0.5, 0.2, 2.0]);
        let b = DVector::from_vec(vec![1.0, -2.0, 0.5]);
        let mut l = a.clone();
        assert!(cholesky_in_place(&mut l));
        let mut x = b.clone();
        cholesky_solve_in_place(&l, &mut x);
        assert!((&a * &x - &b).norm() < 1e-14);
        let mut bad = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(!cholesky_in_place(&mut bad));
    }

    /// The textbook loops on `DMatrix` indices: the reference the slice kernels must equal.
    fn reference_factor(a: &mut DMatrix<f64>) -> bool {
        let n = a.nrows();
        for j in 0..n {
            let mut d = a[(j, j)];
            for k in 0..j {
                d -= a[(j, k)] * a[(j, k)];
            }
            if !(d.is_finite() && d > 0.0) {
                return false;
            }
            let d = d.sqrt();
            a[(j, j)] = d;
            for i in (j + 1)..n {
                let mut s = a[(i, j)];
                for k in 0..j {
                    s -= a[(i, k)] * a[(j, k)];
                }
                a[(i, j)] = s / d;
            }
        }
        true
    }

    fn reference_solve(l: &DMatrix<f64>, b: &mut DVector<f64>) {
        let n = l.nrows();
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= l[(i, k)] * b[k];
            }
            b[i] = s / l[(i, i)];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in (i + 1)..n {
                s -= l[(k, i)] * b[k];
            }
            b[i] = s / l[(i, i)];
        }
    }

    /// Factor and solve give bit for bit the values of the reference loops, for every size
    /// (the dispatched constant ones and the general one).
    #[test]
    fn kernels_equal_the_reference_loops_bit_for_bit() {
        for n in 1..=9 {
            for seed in 0..10 {
                let t = seed as f64;
                let m = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) as f64 + t).sin());
                let a = &m * m.transpose() + DMatrix::identity(n, n) * 0.1;
                let b = DVector::from_fn(n, |i, _| (1.7 * i as f64 - t).cos());
                let (mut l, mut l0) = (a.clone(), a.clone());
                assert!(cholesky_in_place(&mut l));
                assert!(reference_factor(&mut l0));
                assert_eq!(l.as_slice(), l0.as_slice(), "n = {n}");
                let (mut x, mut x0) = (b.clone(), b.clone());
                cholesky_solve_in_place(&l, &mut x);
                reference_solve(&l0, &mut x0);
                let bits = |v: &DVector<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&x), bits(&x0), "n = {n}");
            }
            // Not positive definite: both refuse.
            let mut bad = -DMatrix::<f64>::identity(n, n);
            assert!(!cholesky_in_place(&mut bad.clone()));
            assert!(!reference_factor(&mut bad));
        }
    }
}
