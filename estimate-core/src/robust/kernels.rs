//! The robust kernels: [`Huber`], [`Cauchy`], [`GemanMcClure`], [`Tukey`], [`Welsch`], [`Dcs`].

use super::{RobustError, RobustKernel, check_param};

/// The Huber kernel: quadratic up to `d = k`, linear beyond.
///
/// `ρ(s) = s` for `s ≤ k²`, `2k√s − k²` beyond; `w(s) = min(1, k/√s)`. `k = 1.345` gives 95 %
/// efficiency on Gaussian data.
///
/// # Example
/// ```
/// use estimate_core::{Huber, RobustKernel};
/// let huber = Huber::new(1.345)?;
/// // An inlier costs as without a kernel, an outlier grows only linearly in d.
/// assert_eq!(huber.loss(0.25), 0.25);
/// assert!((huber.loss(9.0) - (2.0 * 1.345 * 3.0 - 1.345 * 1.345)).abs() < 1e-12);
/// assert!((huber.weight(9.0) - 1.345 / 3.0).abs() < 1e-12);
/// # Ok::<(), estimate_core::RobustError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Huber {
    k: f64,
}

impl Huber {
    /// The Huber kernel with threshold `k` (on the whitened norm).
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless `k` is positive and finite.
    pub fn new(k: f64) -> Result<Self, RobustError> {
        Ok(Self {
            k: check_param("huber", "k", k)?,
        })
    }

    /// The threshold `k`.
    #[must_use]
    pub fn k(&self) -> f64 {
        self.k
    }
}

impl RobustKernel for Huber {
    fn name(&self) -> &'static str {
        "huber"
    }

    fn loss(&self, d2: f64) -> f64 {
        if d2 <= self.k * self.k {
            d2
        } else {
            2.0 * self.k * d2.sqrt() - self.k * self.k
        }
    }

    fn weight(&self, d2: f64) -> f64 {
        if d2 <= self.k * self.k {
            1.0
        } else {
            self.k / d2.sqrt()
        }
    }
}

/// The Cauchy (Lorentzian) kernel: `ρ(s) = c² ln(1 + s/c²)`, `w(s) = 1/(1 + s/c²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cauchy {
    c: f64,
}

impl Cauchy {
    /// The Cauchy kernel with scale `c`.
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless `c` is positive and finite.
    pub fn new(c: f64) -> Result<Self, RobustError> {
        Ok(Self {
            c: check_param("cauchy", "c", c)?,
        })
    }

    /// The scale `c`.
    #[must_use]
    pub fn c(&self) -> f64 {
        self.c
    }
}

impl RobustKernel for Cauchy {
    fn name(&self) -> &'static str {
        "cauchy"
    }

    fn loss(&self, d2: f64) -> f64 {
        let c2 = self.c * self.c;
        c2 * (d2 / c2).ln_1p()
    }

    fn weight(&self, d2: f64) -> f64 {
        1.0 / (1.0 + d2 / (self.c * self.c))
    }
}

/// The Geman-McClure kernel: `ρ(s) = c² s/(c² + s)`, `w(s) = c⁴/(c² + s)²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GemanMcClure {
    c: f64,
}

impl GemanMcClure {
    /// The Geman-McClure kernel with scale `c`.
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless `c` is positive and finite.
    pub fn new(c: f64) -> Result<Self, RobustError> {
        Ok(Self {
            c: check_param("geman_mcclure", "c", c)?,
        })
    }

    /// The scale `c`.
    #[must_use]
    pub fn c(&self) -> f64 {
        self.c
    }
}

impl RobustKernel for GemanMcClure {
    fn name(&self) -> &'static str {
        "geman_mcclure"
    }

    fn loss(&self, d2: f64) -> f64 {
        let c2 = self.c * self.c;
        c2 * d2 / (c2 + d2)
    }

    fn weight(&self, d2: f64) -> f64 {
        let c2 = self.c * self.c;
        let q = c2 / (c2 + d2);
        q * q
    }
}

/// Tukey's biweight: `ρ(s) = (c²/3)(1 − (1 − s/c²)³)` for `s ≤ c²` and the constant `c²/3`
/// beyond, `w(s) = (1 − s/c²)²` inside and `0` beyond (outliers are ignored entirely).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tukey {
    c: f64,
}

impl Tukey {
    /// Tukey's biweight with cut-off `c` (on the whitened norm; 4.6851 gives 95 % efficiency).
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless `c` is positive and finite.
    pub fn new(c: f64) -> Result<Self, RobustError> {
        Ok(Self {
            c: check_param("tukey", "c", c)?,
        })
    }

    /// The cut-off `c`.
    #[must_use]
    pub fn c(&self) -> f64 {
        self.c
    }
}

impl RobustKernel for Tukey {
    fn name(&self) -> &'static str {
        "tukey"
    }

    fn loss(&self, d2: f64) -> f64 {
        let c2 = self.c * self.c;
        if d2 <= c2 {
            let q = 1.0 - d2 / c2;
            c2 / 3.0 * (1.0 - q * q * q)
        } else {
            c2 / 3.0
        }
    }

    fn weight(&self, d2: f64) -> f64 {
        let c2 = self.c * self.c;
        if d2 <= c2 {
            let q = 1.0 - d2 / c2;
            q * q
        } else {
            0.0
        }
    }
}

/// The Welsch (Leclerc) kernel: `ρ(s) = c² (1 − exp(−s/c²))`, `w(s) = exp(−s/c²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Welsch {
    c: f64,
}

impl Welsch {
    /// The Welsch kernel with scale `c`.
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless `c` is positive and finite.
    pub fn new(c: f64) -> Result<Self, RobustError> {
        Ok(Self {
            c: check_param("welsch", "c", c)?,
        })
    }

    /// The scale `c`.
    #[must_use]
    pub fn c(&self) -> f64 {
        self.c
    }
}

impl RobustKernel for Welsch {
    fn name(&self) -> &'static str {
        "welsch"
    }

    fn loss(&self, d2: f64) -> f64 {
        let c2 = self.c * self.c;
        -c2 * (-d2 / c2).exp_m1()
    }

    fn weight(&self, d2: f64) -> f64 {
        (-d2 / (self.c * self.c)).exp()
    }
}

/// Dynamic covariance scaling (Agarwal et al. 2013, eq. 9): the residual is scaled by
/// `min(1, 2φ/(φ + s))`, so `w(s) = 1` for `s ≤ φ` and `(2φ/(φ + s))²` beyond; the loss is its
/// integral, `ρ(s) = s` for `s ≤ φ` and `3φ − 4φ²/(φ + s)` beyond (bounded by `3φ`).
///
/// `φ` is on the squared scale, as in the paper (compare it with a χ² value, not a norm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dcs {
    phi: f64,
}

impl Dcs {
    /// Dynamic covariance scaling with parameter `φ`.
    ///
    /// # Errors
    /// [`RobustError::InvalidParameter`] unless `phi` is positive and finite.
    pub fn new(phi: f64) -> Result<Self, RobustError> {
        Ok(Self {
            phi: check_param("dcs", "phi", phi)?,
        })
    }

    /// The parameter `φ`.
    #[must_use]
    pub fn phi(&self) -> f64 {
        self.phi
    }
}

impl RobustKernel for Dcs {
    fn name(&self) -> &'static str {
        "dcs"
    }

    fn loss(&self, d2: f64) -> f64 {
        if d2 <= self.phi {
            d2
        } else {
            3.0 * self.phi - 4.0 * self.phi * self.phi / (self.phi + d2)
        }
    }

    fn weight(&self, d2: f64) -> f64 {
        if d2 <= self.phi {
            1.0
        } else {
            let q = 2.0 * self.phi / (self.phi + d2);
            q * q
        }
    }
}
