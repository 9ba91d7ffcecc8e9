//! Beta special functions and the Beta sampler the planner needs: `ln Gamma`, `ln B`, the
//! regularised incomplete beta function `I_x(a, b)` (continued fraction), its inverse (the
//! quantile, by safeguarded Halley steps with closed forms when a parameter is 1), and exact
//! Beta draws by Marsaglia and Tsang gammas. Tested against scipy's values.

// Negated comparisons (`!(a > b)`) are deliberate: they are true for NaN too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// One draw from `Beta(a, b)`, `a, b > 0`, as `X / (X + Y)` with Marsaglia-Tsang gammas
/// (shape below 1 boosted by `U^(1/a)`). NaN for non-positive or NaN parameters.
pub fn sample_beta<R: Rng + ?Sized>(rng: &mut R, a: f64, b: f64) -> f64 {
    if !(a > 0.0 && b > 0.0) {
        return f64::NAN;
    }
    let x = sample_gamma(rng, a);
    let y = sample_gamma(rng, b);
    x / (x + y)
}

fn sample_gamma<R: Rng + ?Sized>(rng: &mut R, a: f64) -> f64 {
    if a < 1.0 {
        let g = gamma_ge1(rng, a + 1.0);
        let u: f64 = rng.random();
        return g * u.powf(1.0 / a);
    }
    gamma_ge1(rng, a)
}

/// Marsaglia and Tsang (2000), "A simple method for generating gamma variables", `a >= 1`.
#[inline]
fn gamma_ge1<R: Rng + ?Sized>(rng: &mut R, a: f64) -> f64 {
    let d = a - 1.0 / 3.0;
    let c = 1.0 / (3.0 * d.sqrt());
    loop {
        let x: f64 = StandardNormal.sample(rng);
        let v = 1.0 + c * x;
        if v <= 0.0 {
            continue;
        }
        let v = v * v * v;
        let u: f64 = rng.random();
        let x2 = x * x;
        if u < 1.0 - 0.0331 * x2 * x2 || u.ln() < 0.5 * x2 + d * (1.0 - v + v.ln()) {
            return d * v;
        }
    }
}

const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// Stirling's series `ln Gamma(x) - ((x - 1/2) ln x - x + ln sqrt(2 pi))` for `x >= 10`
/// (terms to `x^-13`; truncation error below `1e-16` there).
fn lgamma_correction(x: f64) -> f64 {
    const C: [f64; 7] = [
        1.0 / 12.0,
        -1.0 / 360.0,
        1.0 / 1260.0,
        -1.0 / 1680.0,
        1.0 / 1188.0,
        -691.0 / 360360.0,
        1.0 / 156.0,
    ];
    let t = 1.0 / x;
    let t2 = t * t;
    t * (C[0] + t2 * (C[1] + t2 * (C[2] + t2 * (C[3] + t2 * (C[4] + t2 * (C[5] + t2 * C[6]))))))
}

/// `ln Gamma(x)` for `x > 0` (Stirling's series, shifted up to `x >= 10` by the recurrence);
/// about 1e-15 relative. NaN for `x <= 0`.
pub fn ln_gamma(x: f64) -> f64 {
    if !(x > 0.0) {
        return f64::NAN;
    }
    if x.is_infinite() {
        return f64::INFINITY;
    }
    let mut y = x;
    let mut prod = 1.0;
    while y < 10.0 {
        prod *= y;
        y += 1.0;
    }
    (y - 0.5) * y.ln() - y + LN_SQRT_2PI + lgamma_correction(y) - prod.ln()
}

/// `ln B(a, b)` for `a, b > 0`, without the cancellation of `ln Gamma(a) + ln Gamma(b) -
/// ln Gamma(a + b)` for large arguments (the algorithm of R's `lbeta`).
pub fn ln_beta(a: f64, b: f64) -> f64 {
    if !(a > 0.0 && b > 0.0) {
        return f64::NAN;
    }
    let (p, q) = if a < b { (a, b) } else { (b, a) };
    if p >= 10.0 {
        let corr = lgamma_correction(p) + lgamma_correction(q) - lgamma_correction(p + q);
        let r = p / (p + q);
        -0.5 * q.ln() + LN_SQRT_2PI + corr + (p - 0.5) * r.ln() + q * (-r).ln_1p()
    } else if q >= 10.0 {
        let corr = lgamma_correction(q) - lgamma_correction(p + q);
        ln_gamma(p) + corr + p - p * (p + q).ln() + (q - 0.5) * (-p / (p + q)).ln_1p()
    } else {
        ln_gamma(p) + ln_gamma(q) - ln_gamma(p + q)
    }
}

/// The continued fraction of the incomplete beta function (DLMF 8.17.22; Numerical Recipes
/// `betacf`), `1 / (1 + d_1 / (1 + d_2 / (1 + ...)))` with `d_{2m} = m (b - m) x / ((a + 2m - 1)
/// (a + 2m))` and `d_{2m+1} = -(a + m) (a + b + m) x / ((a + 2m) (a + 2m + 1))`, converging fast
/// for `x < (a + 1) / (a + b + 2)`. Evaluated by the forward recurrence of its convergents,
/// renormalised after every pair of terms (as in Numerical Recipes' 2nd edition): the terms do
/// not depend on the running value, so their divisions overlap, and the dependent chain is one
/// division per pair instead of modified Lentz's four. Falls back to Lentz if a convergent's
/// denominator vanishes.
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const EPS: f64 = 1e-15;
    const MAX_TERMS: usize = 100_000;
    let qab = a + b;
    // Convergents of g = 1 + d_1 / (1 + d_2 / ...): numerators `p`, denominators `q`; h = q / p.
    let (mut p2, mut q2) = (1.0, 1.0); // n - 2 = 0: g_0 = 1
    let d1 = -qab * x / (a + 1.0);
    let (mut p1, mut q1) = (1.0 + d1, 1.0); // n - 1 = 1
    let mut h = q1 / p1;
    if !(p1 != 0.0 && h.is_finite()) {
        return beta_cf_lentz(a, b, x);
    }
    p2 /= p1;
    q2 /= p1;
    q1 = h;
    p1 = 1.0;
    for m in 1..=MAX_TERMS {
        let m = m as f64;
        let m2 = 2.0 * m;
        let even = m * (b - m) * x / ((a + m2 - 1.0) * (a + m2));
        let odd = -(a + m) * (qab + m) * x / ((a + m2) * (a + m2 + 1.0));
        let (pe, qe) = (p1 + even * p2, q1 + even * q2);
        let (po, qo) = (pe + odd * p1, qe + odd * q1);
        if !(po != 0.0 && po.is_finite()) {
            return beta_cf_lentz(a, b, x);
        }
        let r = 1.0 / po;
        let next = qo * r;
        (p2, q2) = (pe * r, qe * r);
        (p1, q1) = (1.0, next);
        let done = (next - h).abs() <= EPS * next.abs();
        h = next;
        if done {
            break;
        }
    }
    h
}

/// The same continued fraction by modified Lentz (Numerical Recipes 3rd ed. `betacf`).
fn beta_cf_lentz(a: f64, b: f64, x: f64) -> f64 {
    const EPS: f64 = 1e-15;
    const TINY: f64 = 1e-300;
    const MAX_TERMS: usize = 100_000;
    let guard = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / guard(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..=MAX_TERMS {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < EPS {
            break;
        }
    }
    h
}

/// `(I_x(a, b), x^a (1 - x)^b / B(a, b))` for `0 < x < 1`, given `ln B(a, b)`.
#[inline]
pub(super) fn inc_beta(x: f64, a: f64, b: f64, ln_b: f64) -> (f64, f64) {
    let front = (a * x.ln() + b * (-x).ln_1p() - ln_b).exp();
    let i = if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    };
    (i.clamp(0.0, 1.0), front)
}

/// The regularised incomplete beta function `I_x(a, b)`: the CDF of `Beta(a, b)` at `x`
/// (`a, b > 0`; NaN otherwise).
pub fn beta_cdf(x: f64, a: f64, b: f64) -> f64 {
    if !(a > 0.0 && b > 0.0) || x.is_nan() {
        return f64::NAN;
    }
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    inc_beta(x, a, b, ln_beta(a, b)).0
}

/// The `p` quantile of `Beta(a, b)`: `x` with `I_x(a, b) = p`, for `a, b > 0` (NaN otherwise),
/// to about 1e-14 relative. Closed forms when `a` or `b` is 1; otherwise Numerical Recipes'
/// starting guess and Halley steps on `I_x - p`, each kept inside the bracket the iterates have
/// established (bisecting when a step leaves it), stopping when a step is below `1e-15 x`.
pub fn beta_quantile(p: f64, a: f64, b: f64) -> f64 {
    if !(a > 0.0 && b > 0.0) || p.is_nan() {
        return f64::NAN;
    }
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    if b == 1.0 {
        return p.powf(1.0 / a); // I_x(a, 1) = x^a
    }
    if a == 1.0 {
        return -((-p).ln_1p() / b).exp_m1(); // I_x(1, b) = 1 - (1 - x)^b
    }
    let ln_b = ln_beta(a, b);
    let mut x = quantile_guess(p, a, b);
    if !(x > 0.0 && x < 1.0) {
        x = 0.5;
    }
    let (a1, b1) = (a - 1.0, b - 1.0);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let (f, front) = inc_beta(x, a, b, ln_b);
        let err = f - p;
        if err == 0.0 {
            return x;
        }
        if err < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let pdf = front / (x * (1.0 - x));
        let mut next = f64::NAN;
        if pdf > 0.0 && pdf.is_finite() {
            let u = err / pdf;
            // Halley's factor, kept within [0.5, 1.5] so that far from the root (where it
            // could shrink the step to nothing) the step stays Newton's.
            let halley = 1.0 - 0.5 * (u * (a1 / x - b1 / (1.0 - x))).clamp(-1.0, 1.0);
            next = x - u / halley;
        }
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        let step = (next - x).abs();
        x = next;
        if step <= 1e-15 * x || hi - lo <= 4.0 * f64::EPSILON * x {
            break;
        }
    }
    x
}

/// Numerical Recipes (3rd ed., `Beta::invbetai`) starting point for the quantile.
fn quantile_guess(p: f64, a: f64, b: f64) -> f64 {
    if a >= 1.0 && b >= 1.0 {
        let pp = if p < 0.5 { p } else { 1.0 - p };
        let t = (-2.0 * pp.ln()).sqrt();
        let mut z = (2.30753 + t * 0.27061) / (1.0 + t * (0.99229 + t * 0.04481)) - t;
        if p < 0.5 {
            z = -z;
        }
        let al = (z * z - 3.0) / 6.0;
        let h = 2.0 / (1.0 / (2.0 * a - 1.0) + 1.0 / (2.0 * b - 1.0));
        let w = z * (al + h).sqrt() / h
            - (1.0 / (2.0 * b - 1.0) - 1.0 / (2.0 * a - 1.0)) * (al + 5.0 / 6.0 - 2.0 / (3.0 * h));
        a / (a + b * (2.0 * w).exp())
    } else {
        let lna = (a / (a + b)).ln();
        let lnb = (b / (a + b)).ln();
        let t = (a * lna).exp() / a;
        let u = (b * lnb).exp() / b;
        let w = t + u;
        if p < t / w { (a * w * p).powf(1.0 / a) } else { 1.0 - (b * w * (1.0 - p)).powf(1.0 / b) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    // Reference values from scipy 1.17.1 (`scipy.stats.beta.ppf(p, a, b)`,
    // `scipy.special.betainc(a, b, x)`, `gammaln(x)`, `betaln(a, b)`), printed with Python's
    // `repr` in a venv under this crate's `.venv`.
    const PPF: [(f64, f64, f64, f64); 62] = [
        (0.25, 1.5, 1.5, 0.2980136233502414),
        (0.01, 1.5, 1.5, 0.032833503301595936),
        (0.5, 1.5, 1.5, 0.5),
        (0.975, 1.5, 1.5, 0.9391697240799026),
        (0.25, 2.0, 3.0, 0.24302208375607628),
        (0.01, 2.0, 3.0, 0.04199863562170072),
        (0.5, 2.0, 3.0, 0.3857275681323895),
        (0.975, 2.0, 3.0, 0.8058795503167565),
        (0.25, 1.0, 7.3, 0.03864208874123207),
        (0.01, 1.0, 7.3, 0.0013758110391209576),
        (0.5, 1.0, 7.3, 0.09058311317517949),
        (0.975, 1.0, 7.3, 0.39669110673918223),
        (0.25, 7.3, 1.0, 0.8270390740421484),
        (0.01, 7.3, 1.0, 0.5321418281213919),
        (0.5, 7.3, 1.0, 0.9094168868248205),
        (0.975, 7.3, 1.0, 0.9965378143595918),
        (0.25, 1.25, 40.5, 0.010791924095785064),
        (0.01, 1.25, 40.5, 0.0006916113488414352),
        (0.5, 1.25, 40.5, 0.022799282780177073),
        (0.975, 1.25, 40.5, 0.09813820375502105),
        (0.25, 40.5, 1.25, 0.9584260576595408),
        (0.01, 40.5, 1.25, 0.8808098115275376),
        (0.5, 40.5, 1.25, 0.9772007172198229),
        (0.975, 40.5, 1.25, 0.9985410693242658),
        (0.25, 3.7, 2.2, 0.4986166092297779),
        (0.01, 3.7, 2.2, 0.18726300014666533),
        (0.5, 3.7, 2.2, 0.6423284362696081),
        (0.975, 3.7, 2.2, 0.9303479279541566),
        (0.25, 12.5, 87.25, 0.10178020511266109),
        (0.01, 12.5, 87.25, 0.060138835489400654),
        (0.5, 12.5, 87.25, 0.12280714218114959),
        (0.975, 12.5, 87.25, 0.19663021428409583),
        (0.25, 150.0, 150.0, 0.4805203254790542),
        (0.01, 150.0, 150.0, 0.43309070362771196),
        (0.5, 150.0, 150.0, 0.5),
        (0.975, 150.0, 150.0, 0.5564453140258343),
        (0.25, 1000.5, 13.75, 0.9841980944334908),
        (0.01, 1000.5, 13.75, 0.9766288814724947),
        (0.5, 1000.5, 13.75, 0.9867616890596927),
        (0.975, 1000.5, 13.75, 0.9926083658058792),
        (0.25, 2.6, 2400.0, 0.0005889369865532428),
        (0.01, 2.6, 2400.0, 0.00012774499762156633),
        (0.5, 2.6, 2400.0, 0.0009472932416339313),
        (0.975, 2.6, 2400.0, 0.002737192105748592),
        (0.25, 3000.25, 1999.75, 0.5953842671088851),
        (0.01, 3000.25, 1999.75, 0.5838776550114408),
        (0.5, 3000.25, 1999.75, 0.6000633410407417),
        (0.975, 3000.25, 1999.75, 0.6135888715187923),
        (0.25, 1.0001, 1.0001, 0.25001308024055974),
        (0.01, 1.0001, 1.0001, 0.010003610465146664),
        (0.5, 1.0001, 1.0001, 0.4999999999999997),
        (0.975, 1.0001, 1.0001, 0.9749932460768711),
        (0.25, 55.5, 4.5, 0.905276677568526),
        (0.01, 55.5, 4.5, 0.8274883016495326),
        (0.5, 55.5, 4.5, 0.929698865526459),
        (0.975, 55.5, 4.5, 0.9766847207173046),
        (0.25, 0.5, 0.5, 0.14644660940672624),
        (0.9, 0.5, 0.5, 0.9755282581475768),
        (0.25, 0.3, 2.0, 0.0041181161550032964),
        (0.9, 0.3, 2.0, 0.40822369358398575),
        (0.25, 4.0, 0.6, 0.8077275721402797),
        (0.9, 4.0, 0.6, 0.9952672678026843),
    ];
    const CDF: [(f64, f64, f64, f64); 7] = [
        (0.3, 2.5, 3.5, 0.29675298929566646),
        (0.01, 1.2, 30.0, 0.18393548833144616),
        (0.999, 50.0, 0.9, 0.9315181985367156),
        (0.5, 500.0, 500.0, 0.5),
        (0.2, 0.5, 0.5, 0.2951672353008665),
        (0.6, 2000.0, 1333.0, 0.4962381645142894),
        (0.05, 1.0, 1.0, 0.05),
    ];
    const LGAMMA: [(f64, f64); 10] = [
        (0.5, 0.5723649429247),
        (1.0, 0.0),
        (1.5, -0.12078223763524526),
        (2.0, 0.0),
        (3.3, 0.9870985778947343),
        (9.99, 12.779315214350195),
        (10.0, 12.801827480081469),
        (25.5, 56.38916764371994),
        (1000.25, 5906.9472682711175),
        (1000000.0, 12815504.569147611),
    ];
    const LBETA: [(f64, f64, f64); 6] = [
        (1.0, 1.0, 0.0),
        (2.5, 7.5, -4.982780372849818),
        (12.0, 3.0, -6.9957661563048505),
        (15.5, 10000.0, -116.23459315997025),
        (3000.25, 1999.75, -3367.5829689922684),
        (0.3, 0.7, 1.3566652413497424),
    ];

    fn close(got: f64, want: f64, rel: f64, abs: f64) -> bool {
        (got - want).abs() <= rel * want.abs() + abs
    }

    #[test]
    fn special_functions_match_scipy() {
        for (x, want) in LGAMMA {
            assert!(
                close(ln_gamma(x), want, 1e-14, 1e-14),
                "ln_gamma({x}) = {} vs {want}",
                ln_gamma(x)
            );
        }
        for (a, b, want) in LBETA {
            assert!(
                close(ln_beta(a, b), want, 1e-14, 1e-14),
                "ln_beta({a}, {b}) = {} vs {want}",
                ln_beta(a, b)
            );
        }
        for (x, a, b, want) in CDF {
            let got = beta_cdf(x, a, b);
            assert!(close(got, want, 1e-12, 1e-14), "I_{x}({a}, {b}) = {got} vs {want}");
        }
        for (p, a, b, want) in PPF {
            let got = beta_quantile(p, a, b);
            assert!(close(got, want, 1e-12, 1e-300), "F^-1({p}; {a}, {b}) = {got} vs {want}");
        }
    }

    #[test]
    fn continued_fraction_evaluations_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        for _ in 0..5000 {
            let a = (rng.random::<f64>() * 8.0).exp() * 0.5;
            let b = (rng.random::<f64>() * 8.0).exp() * 0.5;
            let x = rng.random::<f64>() * (a + 1.0) / (a + b + 2.0);
            let (r, l) = (beta_cf(a, b, x), beta_cf_lentz(a, b, x));
            assert!((r - l).abs() <= 1e-13 * l.abs(), "cf({a}, {b}, {x}): {r} vs {l}");
        }
    }

    #[test]
    fn quantile_inverts_the_cdf_and_edge_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..3000 {
            let a = (rng.random::<f64>() * 9.0).exp(); // 1 .. 8100
            let b = (rng.random::<f64>() * 9.0).exp();
            let p = rng.random::<f64>().clamp(1e-6, 1.0 - 1e-6);
            let x = beta_quantile(p, a, b);
            assert!(x > 0.0 && x < 1.0, "{p} {a} {b} -> {x}");
            let f = beta_cdf(x, a, b);
            let pdf = (((a - 1.0) * x.ln() + (b - 1.0) * (-x).ln_1p()) - ln_beta(a, b)).exp();
            // |F(x) - p| within what a few ulps of x and the CDF's own rounding allow.
            // The CDF's own relative rounding grows with a + b (its exponent is ~(a + b) in size).
            let tol = 1e-13 + 1e-16 * (a + b) + 4.0 * f64::EPSILON * x * pdf;
            assert!((f - p).abs() <= tol, "{p} {a} {b}: F({x}) = {f}");
        }
        assert_eq!(beta_quantile(0.0, 2.0, 3.0), 0.0);
        assert_eq!(beta_quantile(1.0, 2.0, 3.0), 1.0);
        assert!(beta_quantile(0.5, 0.0, 3.0).is_nan());
        assert!(beta_quantile(f64::NAN, 2.0, 3.0).is_nan());
        assert!(beta_cdf(0.5, -1.0, 3.0).is_nan());
        assert_eq!(beta_cdf(-0.5, 2.0, 3.0), 0.0);
        assert_eq!(beta_cdf(1.5, 2.0, 3.0), 1.0);
        assert_eq!(beta_quantile(0.3, 1.0, 1.0), 0.3);
        assert!(ln_gamma(0.0).is_nan() && ln_beta(1.0, -2.0).is_nan());
    }

    #[test]
    fn beta_sampler_has_the_right_distribution() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (a, b) in [(1.0, 1.0), (2.5, 7.5), (40.0, 3.0), (0.4, 0.8), (1500.0, 900.0)] {
            let n = 40000;
            let xs: Vec<f64> = (0..n).map(|_| sample_beta(&mut rng, a, b)).collect();
            let mean = xs.iter().sum::<f64>() / n as f64;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
            let (m, v) = (a / (a + b), a * b / ((a + b).powi(2) * (a + b + 1.0)));
            assert!(
                (mean - m).abs() < 5.0 * (v / n as f64).sqrt(),
                "Beta({a}, {b}) mean {mean} vs {m}"
            );
            assert!((var / v - 1.0).abs() < 0.05, "Beta({a}, {b}) var {var} vs {v}");
            // Kolmogorov-Smirnov distance against the exact CDF (critical value ~1.63 / sqrt(n) at 1%).
            let mut sorted = xs;
            sorted.sort_by(f64::total_cmp);
            let ks = sorted
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    let f = beta_cdf(x, a, b);
                    (f - i as f64 / n as f64).abs().max((f - (i + 1) as f64 / n as f64).abs())
                })
                .fold(0.0, f64::max);
            assert!(ks < 1.63 / (n as f64).sqrt(), "Beta({a}, {b}) KS {ks}");
        }
        assert!(sample_beta(&mut rng, 0.0, 1.0).is_nan());
    }
}
