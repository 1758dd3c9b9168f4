//! Eigenvalues of a real square matrix that always come back.
//!
//! nalgebra's Schur iteration (implicit double-shift QR) has no exceptional shifts, and
//! `complex_eigenvalues` does not bound it: on some matrices it cycles for ever
//! (dimforge/nalgebra#611, #764, #1528). The monodromy matrix of one plain scan point did
//! (N = 3, A_d = 1e-3, λ = −0.65894, Ω_z = 308, 100 + 100 periods: twelve multipliers of
//! nearly one modulus, in nearly degenerate pairs); it hung the whole scan, which a first
//! SIGTERM could not stop either (that waits for the chunk in flight). Here the iteration is
//! bounded, and a matrix on which it does not converge is tried again in other forms similar
//! to it: its transpose, its rows and columns in reverse order, a diagonal scaling by powers of
//! two (all three the same eigenvalue problem exactly, each another Hessenberg form), then a
//! fixed orthogonal similarity (round-off of order ε ‖M‖).

use nalgebra::{Complex, DMatrix, Schur};

/// Double-shift sweeps allowed per try: LAPACK's 30 per eigenvalue (`dhseqr`'s ITMAX).
fn sweeps(dim: usize) -> usize {
    30 * dim.max(10)
}

/// nalgebra's iteration on `a`, bounded.
fn bounded(a: DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    let limit = sweeps(a.nrows());
    let schur = Schur::try_new(a, f64::EPSILON, limit)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}

/// The eigenvalues of the square matrix `m`, or `None` when it has an entry that is not
/// finite or the iteration converges on none of its forms (not seen).
///
/// Where the first try converges (every matrix seen but one), the values are
/// `m.complex_eigenvalues()` bit for bit: the same iteration, only bounded.
pub fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = m.nrows();
    let similar: [&dyn Fn() -> DMatrix<f64>; 4] = [
        &|| m.transpose(),
        &|| DMatrix::from_fn(n, n, |i, j| m[(n - 1 - i, n - 1 - j)]),
        &|| {
            let d = |i: usize| [0.5, 1.0, 2.0, 4.0][i % 4];
            DMatrix::from_fn(n, n, |i, j| m[(i, j)] * d(i) / d(j))
        },
        &|| {
            let q = DMatrix::from_fn(n, n, |i, j| ((1 + i * n + j) as f64 * 0.618_034).fract())
                .qr()
                .q();
            &q * m * q.transpose()
        },
    ];
    bounded(m.clone()).or_else(|| similar.iter().find_map(|form| bounded(form())))
}

/// The eigenvalues of the symmetric matrix `m`: nalgebra's symmetric QR bounded the same way
/// (its `symmetric_eigenvalues` is not bounded either), else the real parts of
/// [`eigenvalues`]; `None` as there.
pub fn symmetric_eigenvalues(m: &DMatrix<f64>) -> Option<Vec<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    match m.clone().try_symmetric_eigen(f64::EPSILON, sweeps(m.nrows())) {
        Some(e) => Some(e.eigenvalues.iter().copied().collect()),
        None => eigenvalues(m).map(|z| z.iter().map(|z| z.re).collect()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    /// Where nalgebra's own iteration converges, the values are its values bit for bit.
    #[test]
    fn converging_matrices_give_nalgebras_values_exactly() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let bits = |z: &[Complex<f64>]| -> Vec<(u64, u64)> {
            z.iter().map(|z| (z.re.to_bits(), z.im.to_bits())).collect()
        };
        for dim in [3, 4, 8, 12, 24] {
            let m = DMatrix::<f64>::from_fn(dim, dim, |_, _| next());
            let want: Vec<_> = m.complex_eigenvalues().iter().copied().collect();
            assert_eq!(bits(&eigenvalues(&m).unwrap()), bits(&want), "dim {dim}");
        }
    }

    /// Where nalgebra's symmetric QR converges, the values are its values bit for bit.
    #[test]
    fn symmetric_matrices_give_nalgebras_values_exactly() {
        for dim in [2, 3, 5, 8, 16] {
            let m = DMatrix::<f64>::from_fn(dim, dim, |i, j| {
                (((i + 1) * (j + 1)) as f64 * 0.754_877_666).fract() - 0.5 + (i == j) as u8 as f64
            });
            let want: Vec<u64> = m.symmetric_eigenvalues().iter().map(|v| v.to_bits()).collect();
            let got: Vec<u64> =
                symmetric_eigenvalues(&m).unwrap().iter().map(|v| v.to_bits()).collect();
            assert_eq!(got, want, "dim {dim}");
        }
    }

    /// The monodromy matrix that hung a scan (see the module docs; its bits as the scan
    /// computed them): nalgebra's iteration does not converge on it, `eigenvalues` returns its
    /// twelve multipliers, each a root of det(M − μI) and each with its conjugate.
    #[test]
    fn the_monodromy_that_hung_a_scan_gives_its_multipliers() {
        let m = DMatrix::from_column_slice(12, 12, &HUNG.map(f64::from_bits));
        let direct = Schur::try_new(m.clone(), f64::EPSILON, sweeps(12));
        assert!(
            direct.is_none(),
            "nalgebra converges on it now: find a matrix that exercises the other forms"
        );
        let z = eigenvalues(&m).expect("multipliers");
        assert_eq!(z.len(), 12);
        let complex = DMatrix::from_fn(12, 12, |i, j| Complex::new(m[(i, j)], 0.0));
        for &mu in &z {
            // Nearly degenerate pairs: the smallest singular value of M − μI, not its
            // determinant, measures how near μ is to an eigenvalue.
            let shifted = &complex - DMatrix::from_diagonal(&DVector::from_element(12, mu));
            let smallest = shifted.singular_values().min();
            assert!(smallest < 1e-13, "{mu}: σ_min {smallest:e}");
            assert!(z.iter().any(|w| (w - mu.conj()).norm() < 1e-14), "{mu} has no conjugate");
            // The orbit is stable: every multiplier near |μ| = 0.969.
            assert!((mu.norm() - 0.9692).abs() < 5e-4, "{mu}");
        }
    }

    #[test]
    fn a_matrix_with_a_non_finite_entry_has_none() {
        let mut m = DMatrix::<f64>::identity(4, 4);
        m[(2, 1)] = f64::INFINITY;
        assert_eq!(eigenvalues(&m), None);
        m[(1, 2)] = f64::INFINITY;
        assert_eq!(symmetric_eigenvalues(&m), None);
    }

    /// The monodromy matrix of the module docs, column by column, as f64 bits.
    #[rustfmt::skip]
    const HUNG: [u64; 144] = [
        0xbfd4b149f3b683a8, 0x3fe4aa1618afb6e4, 0x3fe4aa1618b9df15, 0x3f877187420188ae,
        0x3f6bd24857ecacc0, 0x3f6bd24868991930, 0xbf88f1b3290697c8, 0xbf88d546cb80d2e0,
        0xbf88d546cb87ff5a, 0xbf7644561947738d, 0x3f64207d0b998c98, 0x3f64207d0b577436,
        0x3fe4aa1618a8161c, 0xbfd4b149f3c0970e, 0x3fe4aa1618c98f74, 0x3f6bd247fdb2d080,
        0x3f87718742281a30, 0x3f6bd2483ac53410, 0xbf88d546cb700973, 0xbf88f1b329a0aa75,
        0xbf88d546cb6e6c70, 0x3f64207d0c6a7502, 0xbf7644561878c2b8, 0x3f64207d0c405f48,
        0x3fe4aa1618ad78a8, 0x3fe4aa1618c4c9ce, 0xbfd4b149f3c0fe3e, 0x3f6bd247edb9f2d0,
        0x3f6bd2481a1fea00, 0x3f877187420cb51c, 0xbf88d546cb672502, 0xbf88d546cb5e5b83,
        0xbf88f1b329bc4f06, 0x3f64207d0cbb93ae, 0x3f64207d0cd3964e, 0xbf76445618a555b4,
        0xbf9c72603b2827c4, 0x3f6fd2c3e4ac72c0, 0x3f6fd2c3ee123400, 0xbfd4a89f78847c39,
        0x3fe4a8c6503f0c99, 0x3fe4a8c6503988c8, 0x3f956ccbd7b4c8a9, 0xbf84d99ee6664569,
        0xbf84d99ee661745d, 0xbf88dedf886e0238, 0xbf8899b909337efd, 0xbf8899b909447a4a,
        0x3f6fd2c3e4e1d700, 0xbf9c72603d562e38, 0x3f6fd2c3ff5ea9e0, 0x3fe4a8c65046239d,
        0xbfd4a89f785857c0, 0x3fe4a8c65031dee5, 0xbf84d99ee6306c9b, 0x3f956ccbd780195d,
        0xbf84d99ee65af391, 0xbf8899b90951aec4, 0xbf88dedf8888185f, 0xbf8899b909329a2c,
        0x3f6fd2c3ee070820, 0x3f6fd2c3ff1e1660, 0xbf9c72603e832820, 0x3fe4a8c6504531b4,
        0x3fe4a8c6503670cc, 0xbfd4a89f78455c07, 0xbf84d99ee62fb5f3, 0xbf84d99ee65f0dfa,
        0x3f956ccbd78a31bf, 0xbf8899b9094c938f, 0xbf8899b9091c83b1, 0xbf88dedf887935d7,
        0x3f892ed4dd428eb9, 0x3f88b72d6f102d94, 0x3f88b72d6f14700d, 0x3f9566cc37a50d74,
        0xbf84e10bbfae3135, 0xbf84e10bbf947367, 0x3fef035ae7dfa5d0, 0xbf10a6749359a4e7,
        0xbf10a674936b998e, 0x3f92e819e7d2e520, 0x3f243b2919bd2472, 0x3f243b2919b8baee,
        0x3f88b72d6ec8c63e, 0x3f892ed4de3ad868, 0x3f88b72d6edbef58, 0xbf84e10bc050b8b6,
        0x3f9566cc37951e26, 0xbf84e10bbff253ce, 0xbf10a6749357cce0, 0x3fef035ae829eb89,
        0xbf10a67493274b21, 0x3f243b291a2a6a7a, 0x3f92e819d48d212c, 0x3f243b291a017a2f,
        0x3f88b72d6ed0d0c1, 0x3f88b72d6edfb762, 0x3f892ed4ddfebf44, 0xbf84e10bc037b610,
        0xbf84e10bbff30ef5, 0x3f9566cc379da6df, 0xbf10a67493693d3b, 0xbf10a6749326c6ce,
        0x3fef035ae80a383c, 0x3f243b291a151426, 0x3f243b2919f08d5d, 0x3f92e819dcc7c824,
        0xbf95679a52da62b4, 0x3f84d65f7c3d0a30, 0x3f84d65f7c479bbf, 0x3f88dfef607913e9,
        0x3f889a8071150255, 0x3f889a80711e976d, 0xbf939dacd6154b6c, 0xbf243774d80e581d,
        0xbf243774d80cae78, 0x3feef9762b80c49f, 0xbf28142c4837475f, 0xbf28142c48455f81,
        0x3f84d65f7c2118ae, 0xbf95679a52981433, 0x3f84d65f7c43acce, 0x3f889a8070c3aea8,
        0x3f88dfef60441f84, 0x3f889a8070e6cedb, 0xbf243774d7e827ec, 0xbf939dacc6315e9c,
        0xbf243774d8051720, 0xbf28142c481c8050, 0x3feef9762b3c1a27, 0xbf28142c481718be,
        0x3f84d65f7c2401ec, 0x3f84d65f7c3c047c, 0xbf95679a52c821e7, 0x3f889a8070deead1,
        0x3f889a8070f875ea, 0x3f88dfef600461d2, 0xbf243774d7e8c78c, 0xbf243774d8076065,
        0xbf939dacccf809b0, 0xbf28142c482e24c1, 0xbf28142c481aa50c, 0x3feef9762b596933,
    ];
}
