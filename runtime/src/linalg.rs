//! In-place dense LU with partial pivoting on a preallocated nalgebra matrix, so the
//! stiff integrator factorises without allocating in its step loop.

use nalgebra::{DMatrix, DVector};

/// Factorise `a` in place (L below the diagonal, unit diagonal implied; U on and above).
/// Returns false if a pivot is zero or not finite. Works on the column-major storage
/// directly, column by column, so the inner loops are contiguous and unchecked by index.
pub fn lu_in_place(a: &mut DMatrix<f64>, piv: &mut [usize]) -> bool {
    let n = a.nrows();
    let s = a.as_mut_slice();
    for k in 0..n {
        let col = &s[n * k..n * (k + 1)];
        let mut p = k;
        let mut best = col[k].abs();
        for (i, v) in col.iter().enumerate().skip(k + 1) {
            if v.abs() > best {
                best = v.abs();
                p = i;
            }
        }
        piv[k] = p;
        if !(best > 0.0) || !best.is_finite() {
            return false;
        }
        if p != k {
            for j in 0..n {
                s.swap(p + n * j, k + n * j);
            }
        }
        let (left, right) = s.split_at_mut(n * (k + 1));
        let colk = &mut left[n * k..];
        let d = colk[k];
        for v in &mut colk[k + 1..] {
            *v /= d;
        }
        let lk = &colk[k + 1..];
        for colj in right.chunks_exact_mut(n) {
            let akj = colj[k];
            if akj != 0.0 {
                for (v, l) in colj[k + 1..].iter_mut().zip(lk) {
                    *v -= l * akj;
                }
            }
        }
    }
    true
}

/// Solve with a factorisation from `lu_in_place`, overwriting `b` with the solution.
pub fn lu_solve(a: &DMatrix<f64>, piv: &[usize], b: &mut DVector<f64>) {
    lu_solve_slice(a, piv, b.as_mut_slice());
}

/// `lu_solve` on a slice of the matrix's order.
pub fn lu_solve_slice(a: &DMatrix<f64>, piv: &[usize], b: &mut [f64]) {
    let n = a.nrows();
    let s = a.as_slice();
    for k in 0..n {
        if piv[k] != k {
            b.swap(k, piv[k]);
        }
    }
    // L y = b by columns (unit diagonal), then U x = y by columns, backwards.
    for j in 0..n {
        let bj = b[j];
        if bj != 0.0 {
            let col = &s[n * j + j + 1..n * (j + 1)];
            for (v, l) in b[j + 1..].iter_mut().zip(col) {
                *v -= l * bj;
            }
        }
    }
    for j in (0..n).rev() {
        let col = &s[n * j..n * j + j + 1];
        b[j] /= col[j];
        let bj = b[j];
        if bj != 0.0 {
            for (v, u) in b[..j].iter_mut().zip(col) {
                *v -= u * bj;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_pivoting_system() {
        let m = DMatrix::from_row_slice(3, 3, &[0.0, 2.0, 1.0, 1.0, 1.0, 1.0, 4.0, -1.0, 3.0]);
        let x = DVector::from_vec(vec![1.0, -2.0, 0.5]);
        let mut b = &m * &x;
        let mut a = m.clone();
        let mut piv = vec![0; 3];
        assert!(lu_in_place(&mut a, &mut piv));
        lu_solve(&a, &piv, &mut b);
        assert!((b - x).norm() < 1e-14);
    }
}
