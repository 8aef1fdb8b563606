//! Real polynomials: the characteristic equations of the closed loops.
//!
//! Coefficients are stored in ascending powers (`c[0] + c[1]·x + …`), which
//! makes products and the shift by `z^{-d}` (multiplication by `z^d`) trivial.
//! Roots come from the eigenvalues of the companion matrix (nalgebra's real
//! Schur form), polished by a few Newton steps; the Routh–Hurwitz table gives
//! the continuous-time verdict without computing any root at all, which is
//! what the paper does for eq. (19).

use nalgebra::{Complex, DMatrix, Schur};

use super::AnalysisError;

/// A polynomial with real coefficients in ascending powers.
#[derive(Debug, Clone, PartialEq)]
pub struct Polynomial {
    coeffs: Vec<f64>,
}

impl Polynomial {
    /// Builds `c[0] + c[1]·x + …`; trailing (highest-power) zeros are dropped.
    pub fn new(ascending: Vec<f64>) -> Self {
        let mut coeffs = ascending;
        while coeffs.len() > 1 && coeffs.last() == Some(&0.0) {
            coeffs.pop();
        }
        if coeffs.is_empty() {
            coeffs.push(0.0);
        }
        Self { coeffs }
    }

    /// The constant polynomial `k`.
    pub fn constant(k: f64) -> Self {
        Self::new(vec![k])
    }

    /// `x^n`.
    pub(crate) fn monomial(n: usize) -> Self {
        let mut c = vec![0.0; n + 1];
        if let Some(last) = c.last_mut() {
            *last = 1.0;
        }
        Self { coeffs: c }
    }

    /// Builds from descending coefficients (`a_n x^n + … + a_0`), the textbook order.
    pub fn from_descending(descending: &[f64]) -> Self {
        Self::new(descending.iter().rev().copied().collect())
    }

    /// Coefficients in ascending powers.
    pub(crate) fn coeffs(&self) -> &[f64] {
        &self.coeffs
    }

    /// Degree (0 for constants, including the zero polynomial).
    pub fn degree(&self) -> usize {
        self.coeffs.len() - 1
    }

    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.coeffs.iter().all(|&c| c == 0.0)
    }

    /// Value at a real argument (Horner).
    #[cfg(test)]
    pub(crate) fn eval(&self, x: f64) -> f64 {
        self.coeffs.iter().rev().fold(0.0, |acc, &c| acc * x + c)
    }

    /// Value at a complex argument (Horner); used for frequency responses.
    pub(crate) fn eval_complex(&self, x: Complex<f64>) -> Complex<f64> {
        self.coeffs
            .iter()
            .rev()
            .fold(Complex::new(0.0, 0.0), |acc, &c| acc * x + c)
    }

    /// Product of two polynomials.
    pub(crate) fn mul(&self, other: &Polynomial) -> Polynomial {
        let mut out = vec![0.0; self.coeffs.len() + other.coeffs.len() - 1];
        for (i, &a) in self.coeffs.iter().enumerate() {
            for (j, &b) in other.coeffs.iter().enumerate() {
                if let Some(o) = out.get_mut(i + j) {
                    *o += a * b;
                }
            }
        }
        Polynomial::new(out)
    }

    /// Sum of two polynomials.
    pub fn add(&self, other: &Polynomial) -> Polynomial {
        let n = self.coeffs.len().max(other.coeffs.len());
        let out = (0..n)
            .map(|i| {
                self.coeffs.get(i).copied().unwrap_or(0.0)
                    + other.coeffs.get(i).copied().unwrap_or(0.0)
            })
            .collect();
        Polynomial::new(out)
    }

    /// The polynomial times a scalar.
    pub fn scale(&self, k: f64) -> Polynomial {
        Polynomial::new(self.coeffs.iter().map(|c| c * k).collect())
    }

    /// First derivative.
    pub fn derivative(&self) -> Polynomial {
        if self.coeffs.len() < 2 {
            return Polynomial::constant(0.0);
        }
        Polynomial::new(
            self.coeffs
                .iter()
                .enumerate()
                .skip(1)
                .map(|(i, &c)| c * i as f64)
                .collect(),
        )
    }

    /// All complex roots (with multiplicity).
    ///
    /// Exact zeros at the origin are split off first (the delay line `z^d`
    /// produces many), the rest is normalised to a monic polynomial whose
    /// companion matrix goes to nalgebra's Schur decomposition.
    pub fn roots(&self) -> Result<Vec<Complex<f64>>, AnalysisError> {
        if self.coeffs.iter().any(|c| !c.is_finite()) {
            return Err(AnalysisError::NonFinite {
                what: "polynomial coefficient",
            });
        }
        if self.is_zero() {
            return Err(AnalysisError::ZeroPolynomial);
        }
        let zeros_at_origin = self.coeffs.iter().take_while(|&&c| c == 0.0).count();
        let rest = &self.coeffs[zeros_at_origin..];
        let mut roots = vec![Complex::new(0.0, 0.0); zeros_at_origin];
        let n = rest.len() - 1;
        if n == 0 {
            return Ok(roots);
        }
        let reduced = Polynomial::new(rest.to_vec());
        let deriv = reduced.derivative();
        // QR on a companion matrix can stall on symmetric root sets (z^n − 1
        // is a cyclic permutation matrix); a shifted variable breaks the symmetry.
        for shift in [0.0, 0.137, -0.291, 0.5] {
            let q = if shift == 0.0 {
                reduced.clone()
            } else {
                reduced.shifted(shift)
            };
            if let Some(eig) = companion_eigenvalues(&q) {
                roots.extend(eig.into_iter().map(|r| polish(&reduced, &deriv, r + shift)));
                return Ok(roots);
            }
        }
        Err(AnalysisError::RootsDidNotConverge { degree: n })
    }

    /// `p(y + σ)` as a polynomial in `y` (Taylor shift by Horner's scheme).
    pub(crate) fn shifted(&self, sigma: f64) -> Polynomial {
        let x = Polynomial::new(vec![sigma, 1.0]);
        self.coeffs
            .iter()
            .rev()
            .fold(Polynomial::constant(0.0), |acc, &c| {
                acc.mul(&x).add(&Polynomial::constant(c))
            })
    }
}

/// Eigenvalues of the companion matrix of a polynomial of degree ≥ 1, or
/// `None` if the Schur iteration did not converge.
fn companion_eigenvalues(p: &Polynomial) -> Option<Vec<Complex<f64>>> {
    let c = p.coeffs();
    let n = p.degree();
    let lead = *c.last()?;
    if n == 0 || lead == 0.0 {
        return None;
    }
    let mut companion = DMatrix::<f64>::zeros(n, n);
    for i in 1..n {
        companion[(i, i - 1)] = 1.0;
    }
    for (i, &ci) in c.iter().take(n).enumerate() {
        companion[(i, n - 1)] = -ci / lead;
    }
    let schur = Schur::try_new(companion, f64::EPSILON, 20_000)?;
    Some(schur.complex_eigenvalues().iter().copied().collect())
}
/// A few Newton steps, kept only while they reduce the residual, so clustered
/// roots (where Newton is poor) keep their eigenvalue estimate.
fn polish(p: &Polynomial, dp: &Polynomial, mut r: Complex<f64>) -> Complex<f64> {
    let mut res = p.eval_complex(r).norm();
    for _ in 0..3 {
        let d = dp.eval_complex(r);
        if d.norm() == 0.0 {
            break;
        }
        let next = r - p.eval_complex(r) / d;
        let next_res = p.eval_complex(next).norm();
        if next_res.is_finite() && next_res < res {
            r = next;
            res = next_res;
        } else {
            break;
        }
    }
    r
}

/// The verdict of a Routh–Hurwitz table.
#[derive(Debug, Clone, PartialEq)]
pub struct RouthResult {
    /// First column of the table, highest power first.
    pub first_column: Vec<f64>,
    /// Sign changes in the first column = roots in the open right half-plane
    /// (valid when no first-column entry is zero).
    pub sign_changes: usize,
    /// A zero appeared in the first column: a root on (or symmetric about)
    /// the imaginary axis, the marginal case; counted as not stable.
    pub marginal: bool,
}

impl RouthResult {
    /// All roots strictly in the left half-plane.
    pub(crate) fn is_stable(&self) -> bool {
        !self.marginal && self.sign_changes == 0
    }
}

/// Routh–Hurwitz table of a polynomial in `s`.
pub(crate) fn routh_hurwitz(p: &Polynomial) -> Result<RouthResult, AnalysisError> {
    if p.coeffs().iter().any(|c| !c.is_finite()) {
        return Err(AnalysisError::NonFinite {
            what: "polynomial coefficient",
        });
    }
    if p.is_zero() {
        return Err(AnalysisError::ZeroPolynomial);
    }
    let desc: Vec<f64> = p.coeffs().iter().rev().copied().collect();
    let n = desc.len();
    let width = n.div_ceil(2);
    let mut prev: Vec<f64> = (0..width)
        .map(|i| desc.get(2 * i).copied().unwrap_or(0.0))
        .collect();
    let mut cur: Vec<f64> = (0..width)
        .map(|i| desc.get(2 * i + 1).copied().unwrap_or(0.0))
        .collect();
    // Rounding-error bound of each entry of the current row; an entry below
    // its bound is treated as the zero of the marginal case.
    let mut cur_err: Vec<f64> = vec![0.0; width];
    let mut prev_err: Vec<f64> = vec![0.0; width];
    let mut first = vec![prev[0]];
    let mut marginal = false;
    for _ in 1..n {
        let head = cur[0];
        first.push(head);
        if head.abs() <= cur_err[0] || head == 0.0 {
            marginal = true;
            break;
        }
        let mut next = vec![0.0; width];
        let mut next_err = vec![0.0; width];
        for i in 0..width {
            let a = prev.get(i + 1).copied().unwrap_or(0.0);
            let b = cur.get(i + 1).copied().unwrap_or(0.0);
            let ea = prev_err.get(i + 1).copied().unwrap_or(0.0);
            let eb = cur_err.get(i + 1).copied().unwrap_or(0.0);
            let q = prev[0] / head;
            next[i] = a - q * b;
            next_err[i] = 4.0 * f64::EPSILON * (a.abs() + (q * b).abs()) + ea + (q * eb).abs();
        }
        prev = std::mem::replace(&mut cur, next);
        prev_err = std::mem::replace(&mut cur_err, next_err);
    }
    let sign_changes = first.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
    Ok(RouthResult {
        first_column: first,
        sign_changes,
        marginal,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted_real(mut r: Vec<Complex<f64>>) -> Vec<f64> {
        r.sort_by(|a, b| a.re.total_cmp(&b.re));
        r.iter().map(|c| c.re).collect()
    }

    #[test]
    fn roots_of_known_cubic() {
        // (x − 1)(x − 2)(x − 3) = x³ − 6x² + 11x − 6
        let p = Polynomial::from_descending(&[1.0, -6.0, 11.0, -6.0]);
        let r = sorted_real(p.roots().unwrap());
        for (got, want) in r.iter().zip([1.0, 2.0, 3.0]) {
            assert!((got - want).abs() < 1e-10, "{got} vs {want}");
        }
    }

    #[test]
    fn complex_roots_and_zeros_at_origin() {
        // x²(x² + 4) has roots 0, 0, ±2j
        let p = Polynomial::from_descending(&[1.0, 0.0, 4.0, 0.0, 0.0]);
        let r = p.roots().unwrap();
        assert_eq!(r.len(), 4);
        assert_eq!(r.iter().filter(|c| c.norm() == 0.0).count(), 2);
        let mut im: Vec<f64> = r.iter().filter(|c| c.norm() > 0.0).map(|c| c.im).collect();
        im.sort_by(f64::total_cmp);
        assert!((im[0] + 2.0).abs() < 1e-12 && (im[1] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn roots_of_unity() {
        // z^8 − 1: eight roots on the unit circle
        let p = Polynomial::from_descending(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
        for r in p.roots().unwrap() {
            assert!((r.norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn product_and_sum() {
        let a = Polynomial::new(vec![1.0, 1.0]); // 1 + x
        let b = Polynomial::new(vec![-1.0, 1.0]); // −1 + x
        assert_eq!(a.mul(&b).coeffs(), &[-1.0, 0.0, 1.0]);
        assert_eq!(a.add(&b).coeffs(), &[0.0, 2.0]);
        assert_eq!(a.eval(2.0), 3.0);
    }

    #[test]
    fn routh_textbook_cubic() {
        // s³ + 2s² + 3s + K: stable iff 2·3 > K (textbook: a2·a1 > a3·a0).
        let stable = routh_hurwitz(&Polynomial::from_descending(&[1.0, 2.0, 3.0, 5.0])).unwrap();
        assert!(stable.is_stable());
        assert_eq!(stable.first_column, vec![1.0, 2.0, 0.5, 5.0]);
        let unstable = routh_hurwitz(&Polynomial::from_descending(&[1.0, 2.0, 3.0, 7.0])).unwrap();
        assert_eq!(unstable.sign_changes, 2);
        let marginal = routh_hurwitz(&Polynomial::from_descending(&[1.0, 2.0, 3.0, 6.0])).unwrap();
        assert!(marginal.marginal && !marginal.is_stable());
    }

    #[test]
    fn routh_counts_right_half_plane_roots() {
        // (s − 1)(s + 2)(s + 3) = s³ + 4s² + s − 6: one RHP root
        let r = routh_hurwitz(&Polynomial::from_descending(&[1.0, 4.0, 1.0, -6.0])).unwrap();
        assert_eq!(r.sign_changes, 1);
    }
}
