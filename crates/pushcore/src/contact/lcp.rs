//! Lemke's complementary pivoting method for small dense linear complementarity problems.
//!
//! Finds `z` with `w = M z + q >= 0`, `z >= 0`, `wᵀ z = 0` for `n <= MAX_N`, on fixed-size
//! arrays (no heap). Degenerate pivots are resolved by the lexicographic rule on the rows of
//! the basis inverse, which rules out cycling; the artificial variable `z0` leaves as soon
//! as it ties in the ratio test. The pivot count is bounded.

/// Largest LCP handled: four unknowns per contact, two contacts.
pub(crate) const MAX_N: usize = 8;
/// A dense LCP matrix; only the leading `n x n` block is used.
pub(crate) type Mat = [[f64; MAX_N]; MAX_N];
/// A dense LCP vector; only the first `n` entries are used.
pub(crate) type Vec8 = [f64; MAX_N];

/// Bound on the number of pivots. Lemke needs a handful for `n = 8`; this only stops a
/// numerically broken run.
const MAX_PIVOTS: usize = 64;
/// Relative size below which a column entry is not a pivot candidate.
const PIVOT_TOL: f64 = 1e-13;
/// Relative tolerance under which two ratios tie.
const TIE_TOL: f64 = 1e-11;

// Tableau layout: columns of w, of z, of the artificial z0, and the right-hand side.
const COL_W: usize = 0;
const COL_Z: usize = MAX_N;
const COL_ART: usize = 2 * MAX_N;
const COL_RHS: usize = 2 * MAX_N + 1;
const COLS: usize = 2 * MAX_N + 2;

/// Why Lemke's method stopped without a solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LemkeFailure {
    /// The entering column had no positive entry (secondary ray).
    Ray,
    /// [`MAX_PIVOTS`] reached.
    MaxPivots,
}

/// Solves the LCP `(M, q)` of size `n` into `z`; returns the number of pivots.
pub(crate) fn lemke(m: &Mat, q: &Vec8, n: usize, z: &mut Vec8) -> Result<usize, LemkeFailure> {
    debug_assert!(n <= MAX_N);
    *z = [0.0; MAX_N];
    if q[..n].iter().all(|&qi| qi >= 0.0) {
        return Ok(0);
    }
    // Tableau of  I w - M z - e z0 = q,  initially basic in w.
    let mut t = [[0.0; COLS]; MAX_N];
    let mut basis = [0usize; MAX_N];
    for i in 0..n {
        t[i][COL_W + i] = 1.0;
        for j in 0..n {
            t[i][COL_Z + j] = -m[i][j];
        }
        t[i][COL_ART] = -1.0;
        t[i][COL_RHS] = q[i];
        basis[i] = COL_W + i;
    }
    // z0 enters at the value that makes every w nonnegative; the most negative q_i leaves
    // (ties: the lexicographic rule on the rows of I picks the larger index).
    let mut r = 0;
    for i in 1..n {
        if q[i] <= q[r] {
            r = i;
        }
    }
    pivot(&mut t, n, r, COL_ART);
    let mut leaving = basis[r];
    basis[r] = COL_ART;
    for it in 1..=MAX_PIVOTS {
        let entering = complement(leaving);
        let col_max = (0..n).fold(0.0f64, |a, i| a.max(t[i][entering].abs()));
        let tol = PIVOT_TOL * col_max.max(1.0);
        let mut best: Option<usize> = None;
        for i in 0..n {
            if t[i][entering] > tol {
                best = Some(match best {
                    None => i,
                    Some(b) if lex_less(&t, &basis, n, entering, i, b) => i,
                    Some(b) => b,
                });
            }
        }
        let Some(r) = best else {
            return Err(LemkeFailure::Ray);
        };
        pivot(&mut t, n, r, entering);
        leaving = basis[r];
        basis[r] = entering;
        if leaving == COL_ART {
            for i in 0..n {
                if (COL_Z..COL_Z + n).contains(&basis[i]) {
                    z[basis[i] - COL_Z] = t[i][COL_RHS].max(0.0);
                }
            }
            polish(m, q, n, &basis, z);
            return Ok(it + 1);
        }
    }
    Err(LemkeFailure::MaxPivots)
}

/// Recomputes the basic values of the final basis by Gaussian elimination with partial
/// pivoting on the basis matrix (columns `e_j` for a basic `w_j`, `-M e_j` for a basic `z_j`),
/// which is backward stable where the pivoting sequence of the method need not be; keeps
/// the result only if it lowers the residual. Values at round-off level become zeros.
fn polish(m: &Mat, q: &Vec8, n: usize, basis: &[usize], z: &mut Vec8) {
    let mut a = [[0.0; MAX_N + 1]; MAX_N];
    for i in 0..n {
        for (k, &b) in basis[..n].iter().enumerate() {
            a[i][k] = if b < COL_Z { f64::from(u8::from(b - COL_W == i)) } else { -m[i][b - COL_Z] };
        }
        a[i][n] = q[i];
    }
    for col in 0..n {
        let piv = (col..n).max_by(|&r, &s| a[r][col].abs().total_cmp(&a[s][col].abs())).unwrap_or(col);
        if a[piv][col].abs() < 1e-300 {
            return;
        }
        a.swap(col, piv);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            if f != 0.0 {
                for c in col..=n {
                    a[r][c] -= f * a[col][c];
                }
            }
        }
    }
    let mut x = [0.0; MAX_N];
    for r in (0..n).rev() {
        let mut v = a[r][n];
        for c in r + 1..n {
            v -= a[r][c] * x[c];
        }
        x[r] = v / a[r][r];
    }
    let mut cand = [0.0; MAX_N];
    for (k, &b) in basis[..n].iter().enumerate() {
        if b >= COL_Z {
            cand[b - COL_Z] = x[k].max(0.0);
        }
    }
    let zmax = cand[..n].iter().fold(0.0f64, |a, &b| a.max(b));
    for v in cand[..n].iter_mut() {
        if *v <= 1e-14 * zmax {
            *v = 0.0;
        }
    }
    if cand[..n].iter().all(|v| v.is_finite()) && residual(m, q, n, &cand) <= residual(m, q, n, z) {
        *z = cand;
    }
}

/// The complementary variable's column: `w_i <-> z_i`.
fn complement(col: usize) -> usize {
    if col < COL_Z {
        col + COL_Z
    } else {
        col - COL_Z
    }
}

/// Lexicographic ratio test: is row `i` a better leaving row than row `b` for column `e`?
fn lex_less(t: &[[f64; COLS]; MAX_N], basis: &[usize], n: usize, e: usize, i: usize, b: usize) -> bool {
    let (ri, rb) = (t[i][COL_RHS] / t[i][e], t[b][COL_RHS] / t[b][e]);
    let tol = TIE_TOL * (1.0 + ri.abs().max(rb.abs()));
    if ri < rb - tol {
        return true;
    }
    if ri > rb + tol {
        return false;
    }
    // A tie: let z0 leave if it can, which ends the method.
    if basis[i] == COL_ART {
        return true;
    }
    if basis[b] == COL_ART {
        return false;
    }
    for k in 0..n {
        let (ai, ab) = (t[i][COL_W + k] / t[i][e], t[b][COL_W + k] / t[b][e]);
        let tol = TIE_TOL * (1.0 + ai.abs().max(ab.abs()));
        if ai < ab - tol {
            return true;
        }
        if ai > ab + tol {
            return false;
        }
    }
    false
}

/// Gauss-Jordan pivot on `t[r][c]`.
fn pivot(t: &mut [[f64; COLS]; MAX_N], n: usize, r: usize, c: usize) {
    let inv = 1.0 / t[r][c];
    for v in t[r].iter_mut() {
        *v *= inv;
    }
    t[r][c] = 1.0;
    let row = t[r];
    for i in 0..n {
        if i != r {
            let f = t[i][c];
            if f != 0.0 {
                for (v, rv) in t[i].iter_mut().zip(row.iter()) {
                    *v -= f * rv;
                }
                t[i][c] = 0.0;
            }
        }
    }
}

/// Largest violation of `z >= 0`, `w = M z + q >= 0` and `min(z_i, w_i) = 0`, each row
/// relative to its own scale `|q_i| + Σ_j |M_ij z_j|` plus `1e-6` times the largest row
/// scale (so that round-off in an all-but-zero row does not count); used to accept or reject
/// a pivoting result.
pub(crate) fn residual(m: &Mat, q: &Vec8, n: usize, z: &Vec8) -> f64 {
    let mut w = [0.0; MAX_N];
    let mut s = [0.0; MAX_N];
    for i in 0..n {
        w[i] = q[i];
        s[i] = q[i].abs();
        for j in 0..n {
            w[i] += m[i][j] * z[j];
            s[i] += (m[i][j] * z[j]).abs();
        }
    }
    let floor = 1e-6 * s[..n].iter().fold(0.0f64, |a, &b| a.max(b)) + 1e-300;
    let mut worst = 0.0f64;
    for i in 0..n {
        if z[i] < 0.0 {
            return f64::INFINITY;
        }
        let si = s[i] + floor;
        worst = worst.max(-w[i] / si).max(z[i].min(w[i].max(0.0)) / si);
    }
    if worst.is_nan() {
        f64::INFINITY
    } else {
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn random_psd(n: usize, seed: &[f64]) -> Mat {
        // M = Lᵀ L + skew part: positive semidefinite plus skew-symmetric is copositive-plus.
        let mut l = [[0.0; MAX_N]; MAX_N];
        for i in 0..n {
            for j in 0..n {
                l[i][j] = seed[(i * n + j) % seed.len()] * ((i + 2 * j) as f64).cos();
            }
        }
        let mut m = [[0.0; MAX_N]; MAX_N];
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    m[i][j] += l[k][i] * l[k][j];
                }
                m[i][j] += 0.3 * (seed[(i + 3 * j) % seed.len()] - seed[(j + 3 * i) % seed.len()]);
            }
            m[i][i] += 1e-3;
        }
        m
    }

    proptest! {
        #[test]
        fn solves_copositive_plus_problems(
            n in 1usize..=MAX_N,
            seed in prop::collection::vec(-1.0f64..1.0, 64),
            qv in prop::array::uniform8(-1.0f64..1.0),
        ) {
            let m = random_psd(n, &seed);
            let mut z = [0.0; MAX_N];
            lemke(&m, &qv, n, &mut z).expect("a positive definite LCP is solvable");
            prop_assert!(residual(&m, &qv, n, &z) < 1e-9);
        }
    }

    #[test]
    fn degenerate_rhs_is_handled() {
        // Many zero entries in q and repeated rows.
        let mut m = [[0.0; MAX_N]; MAX_N];
        let n = 4;
        for i in 0..n {
            for j in 0..n {
                m[i][j] = if i == j { 2.0 } else { 1.0 };
            }
        }
        let q = [-1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut z = [0.0; MAX_N];
        lemke(&m, &q, n, &mut z).unwrap();
        assert!(residual(&m, &q, n, &z) < 1e-12);
    }
}
