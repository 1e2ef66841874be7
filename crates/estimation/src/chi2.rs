//! Chi-square quantiles for innovation gates: the regularised lower incomplete gamma
//! function P(a, x) (series below a + 1, Lentz continued fraction above; Numerical Recipes
//! sec. 6.2) and its inversion by bisection on the monotone CDF.

/// ln Gamma(x) for x > 0 (Lanczos, g = 7, n = 9; relative error below 1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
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
        // Reflection.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised lower incomplete gamma function P(a, x), a > 0, x >= 0.
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let mut sum = 1.0 / a;
        let mut del = sum;
        let mut ap = a;
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - gln).exp().min(1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (-x + a * x.ln() - gln).exp() * h).max(0.0)
    }
}

/// The chi-square CDF with `dof` degrees of freedom at `x`.
///
/// ```
/// use state_estimation::{chi2_cdf, chi2_quantile};
/// // Two degrees of freedom: F(x) = 1 - exp(-x / 2) in closed form.
/// assert!((chi2_cdf(2, 3.0) - (1.0 - (-1.5f64).exp())).abs() < 1e-12);
/// // The inverse of the quantile the innovation gate uses.
/// assert!((chi2_cdf(3, chi2_quantile(3, 0.9999)) - 0.9999).abs() < 1e-9);
/// ```
pub fn chi2_cdf(dof: usize, x: f64) -> f64 {
    gamma_p(dof as f64 / 2.0, x / 2.0)
}

/// The `p`-quantile of the chi-square distribution with `dof` degrees of freedom
/// (0 < p < 1, dof >= 1): the innovation gate of a `dof`-dimensional measurement that
/// passes a fraction `p` of consistent readings. Accurate to 1e-10 relative.
///
/// ```
/// use state_estimation::chi2_quantile;
/// // The tables' 95 % points.
/// assert!((chi2_quantile(1, 0.95) - 3.841_458_820_694_124).abs() < 1e-9);
/// assert!((chi2_quantile(3, 0.95) - 7.814_727_903_251_178).abs() < 1e-9);
/// ```
pub fn chi2_quantile(dof: usize, p: f64) -> f64 {
    if dof == 0 || !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    let (mut lo, mut hi) = (0.0, dof as f64 + 10.0);
    while chi2_cdf(dof, hi) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(dof, mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-12 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_the_tables() {
        // (dof, p, quantile): standard chi-square tables (e.g. NIST/SEMATECH e-Handbook,
        // table 1.3.6.7.4), to the digits they print.
        for (dof, p, q) in [
            (1, 0.95, 3.841),
            (2, 0.95, 5.991),
            (3, 0.95, 7.815),
            (4, 0.99, 13.277),
            (6, 0.95, 12.592),
            (10, 0.999, 29.588),
            (2, 0.05, 0.103),
            (5, 0.025, 0.831),
            (20, 0.975, 34.170),
        ] {
            let got = chi2_quantile(dof, p);
            assert!((got - q).abs() < 6e-4, "dof {dof}, p {p}: {got} vs {q}");
            assert!((chi2_cdf(dof, got) - p).abs() < 1e-10);
        }
        // Closed forms: dof 2 is exponential, Q = -2 ln(1 - p).
        for p in [0.1, 0.5, 0.9, 0.9999] {
            let exact = -2.0 * (1.0f64 - p).ln();
            assert!((chi2_quantile(2, p) - exact).abs() < 1e-9 * exact.max(1.0));
        }
        assert!(chi2_quantile(0, 0.5).is_nan() && chi2_quantile(3, 1.0).is_nan());
    }
}
