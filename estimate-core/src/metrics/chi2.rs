//! The χ² distribution's CDF and quantile, for NEES consistency bounds.
//!
//! Written here rather than pulling in `statrs` (a large dependency for two functions): the
//! regularised lower incomplete gamma `P(a, x)` by its series (x < a + 1) or Lentz's continued
//! fraction for `Q = 1 − P` (Numerical Recipes §6.2), `ln Γ` by the Lanczos approximation
//! (g = 7, 9 terms, ≈1e-15 relative), and the quantile from the Wilson–Hilferty cube-root normal
//! approximation (Wilson & Hilferty 1931) refined by safeguarded Newton steps on
//! `P(k/2, x/2) − p` to full double precision. Tested against table values.

use std::f64::consts::PI;

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7).
#[must_use]
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(π x).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised lower incomplete gamma function `P(a, x) = γ(a, x) / Γ(a)`, `a > 0`, `x ≥ 0`.
#[must_use]
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x < a + 1.0 {
        gamma_series(a, x)
    } else {
        1.0 - gamma_cf(a, x)
    }
}

/// The regularised upper incomplete gamma function `Q(a, x) = 1 − P(a, x)`.
#[must_use]
pub fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if x < a + 1.0 {
        1.0 - gamma_series(a, x)
    } else {
        gamma_cf(a, x)
    }
}

fn gamma_series(a: f64, x: f64) -> f64 {
    let mut ap = a;
    let mut sum = 1.0 / a;
    let mut del = sum;
    for _ in 0..10_000 {
        ap += 1.0;
        del *= x / ap;
        sum += del;
        if del.abs() < sum.abs() * 1e-17 {
            break;
        }
    }
    sum * (-x + a * x.ln() - ln_gamma(a)).exp()
}

fn gamma_cf(a: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..10_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < TINY {
            d = TINY;
        }
        c = b + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-17 {
            break;
        }
    }
    (-x + a * x.ln() - ln_gamma(a)).exp() * h
}

/// The χ² CDF with `k` degrees of freedom, `P(k/2, x/2)`.
#[must_use]
pub fn chi2_cdf(k: f64, x: f64) -> f64 {
    gamma_p(0.5 * k, 0.5 * x)
}

/// The χ² density with `k` degrees of freedom.
fn chi2_pdf(k: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let h = 0.5 * k;
    ((h - 1.0) * x.ln() - 0.5 * x - h * std::f64::consts::LN_2 - ln_gamma(h)).exp()
}

/// The standard normal quantile (Acklam's rational approximation, ≈1e-9 relative): only the
/// starting point of the Newton refinement, so its accuracy does not limit the result.
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The χ² quantile: the `x` with `P(χ²_k ≤ x) = p`, for `k > 0` and `0 < p < 1`
/// (`NaN` outside that domain).
///
/// Wilson–Hilferty start `k (1 − 2/(9k) + z √(2/(9k)))³`, then Newton steps on the CDF kept inside
/// a bisection bracket, to ≈1e-14 relative.
#[must_use]
pub fn chi2_quantile(k: f64, p: f64) -> f64 {
    if !(k > 0.0 && p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    let z = normal_quantile(p);
    let c = 2.0 / (9.0 * k);
    let wh = k * (1.0 - c + z * c.sqrt()).powi(3);
    let mut x = if wh > 0.0 { wh } else { k * 1e-3 };
    // F(x) = CDF(x) − p, computed through Q in the upper half for accuracy.
    let f = |x: f64| {
        if p > 0.5 {
            (1.0 - p) - gamma_q(0.5 * k, 0.5 * x)
        } else {
            chi2_cdf(k, x) - p
        }
    };
    let mut lo = 0.0_f64;
    let mut hi = x.max(1.0);
    while f(hi) < 0.0 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let fx = f(x);
        if fx == 0.0 {
            return x;
        }
        if fx < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let pdf = chi2_pdf(k, x);
        let mut next = if pdf > 0.0 { x - fx / pdf } else { f64::NAN };
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - x).abs() <= 1e-15 * x.abs() {
            return next;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_known_values() {
        assert!((ln_gamma(1.0)).abs() < 1e-14);
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-14);
        assert!((ln_gamma(10.0) - 362_880.0_f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn quantiles_match_tables() {
        // (k, p, table value to the printed digits)
        let table = [
            (10.0, 0.975, 20.483),
            (100.0, 0.025, 74.222),
            (1.0, 0.95, 3.841),
            (2.0, 0.95, 5.991),
            (3.0, 0.975, 9.348),
            (6.0, 0.025, 1.237),
            (1.0, 0.025, 0.000_982),
            (600.0, 0.975, 669.769),
        ];
        for (k, p, v) in table {
            let q = chi2_quantile(k, p);
            assert!((q - v).abs() < 6e-4 * v.max(1.0), "k={k} p={p}: {q} vs {v}");
            // And the CDF inverts it to near machine precision.
            assert!((chi2_cdf(k, q) - p).abs() < 1e-13, "k={k} p={p}");
        }
        // Exact for k = 2: x = −2 ln(1 − p).
        let q = chi2_quantile(2.0, 0.95);
        assert!((q - (-2.0 * 0.05_f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn quantiles_match_scipy_to_full_precision() {
        // scipy.stats.chi2.ppf(p, k), scipy 1.17.1.
        let reference = [
            (10.0, 0.975, 20.483_177_350_807_388),
            (100.0, 0.025, 74.221_927_474_923_73),
            (1.0, 0.025, 0.000_982_069_117_175_255_5),
            (6.0, 0.025, 1.237_344_245_791_202_7),
            (600.0, 0.975, 669.769_152_216_411_2),
        ];
        for (k, p, v) in reference {
            let q = chi2_quantile(k, p);
            assert!(((q - v) / v).abs() < 1e-10, "k={k} p={p}: {q} vs {v}");
        }
    }

    #[test]
    fn quantile_domain() {
        assert!(chi2_quantile(0.0, 0.5).is_nan());
        assert!(chi2_quantile(3.0, 1.0).is_nan());
        assert!(chi2_quantile(3.0, 0.0).is_nan());
    }
}
