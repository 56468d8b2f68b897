//! In-place dense LU with partial pivoting on a preallocated nalgebra matrix, so the
//! stiff integrator factorises without allocating in its step loop.

use nalgebra::{DMatrix, DVector};

/// Factorise `a` in place (L below the diagonal, unit diagonal implied; U on and above).
/// Returns false if a pivot is zero or not finite.
pub fn lu_in_place(a: &mut DMatrix<f64>, piv: &mut [usize]) -> bool {
    let n = a.nrows();
    for k in 0..n {
        let mut p = k;
        let mut best = a[(k, k)].abs();
        for i in k + 1..n {
            let v = a[(i, k)].abs();
            if v > best {
                best = v;
                p = i;
            }
        }
        piv[k] = p;
        if !(best > 0.0) || !best.is_finite() {
            return false;
        }
        if p != k {
            a.swap_rows(p, k);
        }
        let d = a[(k, k)];
        for i in k + 1..n {
            a[(i, k)] /= d;
        }
        for j in k + 1..n {
            let akj = a[(k, j)];
            if akj != 0.0 {
                for i in k + 1..n {
                    let l = a[(i, k)];
                    a[(i, j)] -= l * akj;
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

/// `lu_solve` on a slice of the matrix's order. Column by column over the column-major
/// storage, so the inner loops are slice zips without bounds checks: for the 1×1 to
/// 20×20 matrices of a model's Newton blocks and Rosenbrock stages, index arithmetic
/// would cost more than the arithmetic.
pub fn lu_solve_slice(a: &DMatrix<f64>, piv: &[usize], b: &mut [f64]) {
    let n = a.nrows();
    let data = a.as_slice();
    for k in 0..n {
        if piv[k] != k {
            b.swap(k, piv[k]);
        }
    }
    // L y = b (unit diagonal).
    for j in 0..n {
        let (head, tail) = b.split_at_mut(j + 1);
        let bj = head[j];
        if bj != 0.0 {
            for (v, l) in tail.iter_mut().zip(&data[n * j + j + 1..n * (j + 1)]) {
                *v -= l * bj;
            }
        }
    }
    // U x = y.
    for j in (0..n).rev() {
        let (head, tail) = b.split_at_mut(j);
        let xj = tail[0] / data[n * j + j];
        tail[0] = xj;
        if xj != 0.0 {
            for (v, u) in head.iter_mut().zip(&data[n * j..n * j + j]) {
                *v -= u * xj;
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
