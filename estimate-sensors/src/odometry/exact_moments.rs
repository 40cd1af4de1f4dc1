//! Exact first and second moments of a differential-drive pose increment under Gaussian wheel
//! and heading errors, and its exact cross-covariance with the previous pose.
//!
//! Source: Mirats Tur & Albores Borja (2007) — Sec. II eqs. 1-3 (pose and covariance recursion,
//! cross terms through the eigen-decomposition `cov[P_{k-1}] = Q λ Qᵀ`) and Appendix B eqs. 15-28
//! (the moments of the increment for a differential drive). The extracted text of eqs. 17-27 is
//! garbled; the grouping with `k1..k5` used here is the one of the project's `EQUATIONS.md`
//! (`k1 = (Δd_r + Δd_l)²`, `k2 = Δd_r² − Δd_l²`, `k3 = Δd_r Δd_l`, `k4 = σ_r² + σ_l²`,
//! `k5 = σ_r² − σ_l²`), which matches the printed pieces (the paper prints `k1 + 2k3` and
//! `k1 − 2k3` with what appears to be `k1 = Δd_r² + Δd_l²`; both are the same numbers).
//!
//! Model (paper eq. 15, heading taken at the start of the step):
//! `Δx = s cos θ̂`, `Δy = s sin θ̂`, `Δθ = (Δd̂_r − Δd̂_l)/b`, `s = (Δd̂_r + Δd̂_l)/2`,
//! `Δd̂ = Δd + ε`, `θ̂ = θ + ε_θ`.
//!
//! *Derived* generalisation (not in the paper): the heading used for the translation may be
//! `θ̂ + c Δθ̂`, with `c = ½` for the midpoint integration of Bakirci et al. (eqs. 11-13). The
//! wheel errors then enter the angle too, but every quantity is still of the form
//! `E[p(z) e^{iκv}]` with `(z, v)` jointly Gaussian and `p` a polynomial of degree ≤ 2, and
//! `E[p(z) e^{iκv}] = e^{−κ²σ_v²/2} E[p(z + iκ cov(z, v))]` (complete the square). With `c = 0`
//! this reduces exactly to eqs. 22-28 (tested).

use nalgebra::{Complex, Matrix3, SymmetricEigen, Vector3};

/// The inputs of one differential-drive step as seen by the moment computations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelStep {
    /// Mean right wheel displacement Δd_r (m).
    pub right: f64,
    /// Mean left wheel displacement Δd_l (m).
    pub left: f64,
    /// Variance σ_r² of the right displacement (m²).
    pub var_right: f64,
    /// Variance σ_l² of the left displacement (m²).
    pub var_left: f64,
    /// Wheel separation b (m).
    pub wheel_base: f64,
    /// Fraction `c` of the step's rotation added to the heading used for the translation:
    /// 0 for the paper's eq. 15 (Euler), ½ for midpoint integration.
    pub heading_fraction: f64,
}

/// First and second moments of the increment ΔP = (Δx, Δy, Δθ) in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IncrementMoments {
    /// `E[ΔP]` (paper eq. 28).
    pub mean: Vector3<f64>,
    /// `E[ΔP ΔPᵀ]` (paper eq. 2).
    pub second: Matrix3<f64>,
    /// `cov[ΔP] = E[ΔP ΔPᵀ] − E[ΔP] E[ΔP]ᵀ` (paper eq. 1).
    pub covariance: Matrix3<f64>,
}

/// The scalar Gaussian statistics shared by the formulas.
struct Stats {
    s: f64,      // mean of s
    w: f64,      // mean of Δθ
    var_a: f64,  // var of the s error
    var_t: f64,  // var of the Δθ error
    cov_at: f64, // cov(s error, Δθ error)
}

impl WheelStep {
    fn stats(&self) -> Stats {
        let b = self.wheel_base;
        Stats {
            s: 0.5 * (self.right + self.left),
            w: (self.right - self.left) / b,
            var_a: 0.25 * (self.var_right + self.var_left),
            var_t: (self.var_right + self.var_left) / (b * b),
            cov_at: (self.var_right - self.var_left) / (2.0 * b),
        }
    }

    /// `E[s e^{i(θ0 + c Δθ̂)}]` over the wheel errors alone, `θ0` deterministic.
    fn wheel_phasor(&self, theta: f64) -> Complex<f64> {
        let st = self.stats();
        let c = self.heading_fraction;
        let var_v = c * c * st.var_t;
        let cov_av = c * st.cov_at;
        let phase = Complex::from_polar(1.0, theta + c * st.w);
        phase * (-0.5 * var_v).exp() * Complex::new(st.s, cov_av)
    }
}

/// Appendix B eqs. 16-28 literally, with the `k1..k5` grouping (heading at the start of the
/// step, i.e. `heading_fraction` is ignored and taken as 0). `theta` is the mean heading of
/// P_{k-1} and `var_theta` its variance σ_θ².
pub fn paper_moments(step: &WheelStep, theta: f64, var_theta: f64) -> IncrementMoments {
    let (r, l, b) = (step.right, step.left, step.wheel_base);
    let k1 = (r + l) * (r + l); // eq. 17 (EQUATIONS.md grouping)
    let k2 = r * r - l * l; // eq. 18
    let k3 = r * l; // eq. 19
    let k4 = step.var_right + step.var_left; // eq. 20
    let k5 = step.var_right - step.var_left; // eq. 21
    let e1 = (-0.5 * var_theta).exp(); // E[cos θ̂] = cos θ e^{-σ²/2}
    let e2 = (-2.0 * var_theta).exp(); // E[cos 2θ̂] = cos 2θ e^{-2σ²}
    let (s2, c2) = (2.0 * theta).sin_cos();
    let (s1, c1) = theta.sin_cos();
    let exx = (k1 + k4) / 4.0 * (0.5 + 0.5 * c2 * e2); // eq. 22
    let eyy = (k1 + k4) / 4.0 * (0.5 - 0.5 * c2 * e2); // eq. 25
    let exy = (k1 + k4) / 4.0 * (0.5 * s2 * e2); // eq. 23
    let ext = (k2 + k5) / (2.0 * b) * c1 * e1; // eq. 24
    let eyt = (k2 + k5) / (2.0 * b) * s1 * e1; // eq. 26
    let ett = (k1 - 4.0 * k3 + k4) / (b * b); // eq. 27
    let second = Matrix3::new(exx, exy, ext, exy, eyy, eyt, ext, eyt, ett);
    let half = 0.5 * (r + l);
    let mean = Vector3::new(half * c1 * e1, half * s1 * e1, (r - l) / b); // eq. 28
    IncrementMoments {
        mean,
        second,
        covariance: second - mean * mean.transpose(),
    }
}

/// Exact moments of the increment for any `heading_fraction` (*derived* generalisation of
/// eqs. 22-28 to midpoint integration; see the module documentation).
pub fn increment_moments(step: &WheelStep, theta: f64, var_theta: f64) -> IncrementMoments {
    let st = step.stats();
    let c = step.heading_fraction;
    // v = ε_θ + c·t, the zero-mean error of the translation heading φ̂ = φ0 + v.
    let var_v = var_theta + c * c * st.var_t;
    let cov_av = c * st.cov_at;
    let cov_tv = c * st.var_t;
    let phi0 = theta + c * st.w;
    let e1 = Complex::from_polar((-0.5 * var_v).exp(), phi0);
    let e2 = Complex::from_polar((-2.0 * var_v).exp(), 2.0 * phi0);
    let i = Complex::new(0.0, 1.0);
    // E[s e^{iφ̂}]
    let m1 = e1 * (st.s + i * cov_av);
    // E[s² e^{2iφ̂}]
    let z = st.s + i * (2.0 * cov_av);
    let m2 = e2 * (z * z + st.var_a);
    // E[s Δθ̂ e^{iφ̂}]
    let m3 = e1 * ((st.s + i * cov_av) * (st.w + i * cov_tv) + st.cov_at);
    let ess = st.s * st.s + st.var_a;
    let exx = 0.5 * ess + 0.5 * m2.re;
    let eyy = 0.5 * ess - 0.5 * m2.re;
    let exy = 0.5 * m2.im;
    let ett = st.w * st.w + st.var_t;
    let second = Matrix3::new(exx, exy, m3.re, exy, eyy, m3.im, m3.re, m3.im, ett);
    let mean = Vector3::new(m1.re, m1.im, st.w);
    IncrementMoments {
        mean,
        second,
        covariance: second - mean * mean.transpose(),
    }
}

/// cov[P_{k-1}, ΔP_k] by Stein's lemma (*derived*, EQUATIONS.md): the error ε of P_{k-1} is
/// zero-mean Gaussian with covariance `prev_cov`, ΔP depends on it only through ε_θ, so
/// `E[ε_i g] = cov(ε_i, ε_θ) E[∂g/∂ε_θ]` with `∂Δx/∂ε_θ = −Δy`, `∂Δy/∂ε_θ = Δx`,
/// `∂Δθ/∂ε_θ = 0`: the cross-covariance is `prev_cov[:, θ] · (−E[Δy], E[Δx], 0)`.
pub fn cross_covariance_stein(
    step: &WheelStep,
    theta: f64,
    prev_cov: &Matrix3<f64>,
) -> Matrix3<f64> {
    let m = increment_moments(step, theta, prev_cov[(2, 2)]).mean;
    let d = Vector3::new(-m.y, m.x, 0.0);
    prev_cov.column(2) * d.transpose()
}

/// cov[P_{k-1}, ΔP_k] by the paper's route (Sec. II): decompose `cov[P_{k-1}] = Q λ Qᵀ`, write the
/// error as `ε = Q γ` with independent `γ_j ~ N(0, λ_j)`, so `ε_θ = Σ_j q_j γ_j` (`q = Q[θ, :]`) and
/// `E[γ_j e^{iε_θ}] = i q_j λ_j Π_m e^{−q_m² λ_m / 2}` (each factor is a scalar Gaussian
/// characteristic function), then `cov[ε, ΔP] = Q E[γ ΔPᵀ]`. The paper does not print the final
/// expressions ("quite complicated"); this is the computation it outlines.
pub fn cross_covariance_eigen(
    step: &WheelStep,
    theta: f64,
    prev_cov: &Matrix3<f64>,
) -> Matrix3<f64> {
    let eig = SymmetricEigen::new(*prev_cov);
    let q = eig.eigenvectors;
    let lambda = eig.eigenvalues.map(|l| l.max(0.0));
    // Π_m E[e^{i q_m γ_m}]
    let char_prod: f64 = (0..3)
        .map(|m| (-0.5 * q[(2, m)] * q[(2, m)] * lambda[m]).exp())
        .product();
    // Wheel part, independent of γ: E[s e^{i(θ + cΔθ̂)}].
    let wheel = step.wheel_phasor(theta);
    let mut g = Matrix3::zeros(); // E[γ ΔPᵀ], row j
    for j in 0..3 {
        let e_gamma = Complex::new(0.0, q[(2, j)] * lambda[j] * char_prod);
        let v = e_gamma * wheel; // E[γ_j s e^{iφ̂}]
        g[(j, 0)] = v.re;
        g[(j, 1)] = v.im;
        // E[γ_j Δθ] = 0: Δθ does not depend on the previous heading.
    }
    q * g
}

/// The full recursion of Sec. II eqs. 1-3 for one step: returns `(E[P_k], cov[P_k])` with
/// `P_k = P_{k-1} + ΔP_k`, `cov[P_k] = cov[P_{k-1}] + cov[ΔP_k] + C + Cᵀ`,
/// `C = cov[P_{k-1}, ΔP_k]` (Stein form).
pub fn propagate(
    step: &WheelStep,
    prev: &Vector3<f64>,
    prev_cov: &Matrix3<f64>,
) -> (Vector3<f64>, Matrix3<f64>) {
    let m = increment_moments(step, prev.z, prev_cov[(2, 2)]);
    let c = cross_covariance_stein(step, prev.z, prev_cov);
    let cov = prev_cov + m.covariance + c + c.transpose();
    (prev + m.mean, 0.5 * (cov + cov.transpose()))
}
