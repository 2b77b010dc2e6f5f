//! exp, ln, log1p and tanh for f32 without branches or calls, so that loops over slices of
//! them vectorise (libm's scalar calls were ~17% of an RCE update at obs 55 / act 7 / 64 hidden
//! units: `examples/update_speed.rs`, `docs/learners.md`). Cephes-style: range reduction to a
//! small interval, a minimax polynomial there, the exponent put back by bit arithmetic; every
//! branch is a select. Tested below against f64's functions: within 2–4 f32 ulps.

/// ln 2 split so that n·LN2_HI is exact for the n of f32's range.
const LN2_HI: f32 = 0.693_359_4;
const LN2_LO: f32 = -2.121_944_4e-4;

/// e^x. Below about −87.3 the result is 0 (no subnormals); above 88.72 it is +∞; between 88.38
/// and 88.72, where e^x nears f32's largest value, it is e^88.38 (softplus and tanh never ask
/// for it; sigmoid of −88.5 is then 4e−39 instead of 3.6e−39); NaN stays NaN.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    // Above 88.376 the reduced n would be 128, past f32's largest exponent.
    let xc = x.clamp(-87.336_54, 88.376_26);
    // Round to nearest by the 1.5·2²³ trick (no call, unlike f32::round without SSE4.1).
    const ROUND: f32 = 12_582_912.0;
    let n = (xc * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = xc - n * LN2_HI - n * LN2_LO;
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    let scaled = e * f32::from_bits(((n as i32 + 127) << 23) as u32);
    let scaled = if x > 88.722_83 { f32::INFINITY } else { scaled };
    let scaled = if x < -87.336_54 { 0.0 } else { scaled };
    if x.is_nan() { x } else { scaled }
}

/// ln x for x > 0 (normal numbers; a subnormal or 0 gives a large negative number, not −∞;
/// a negative x gives NaN, +∞ stays +∞).
#[inline(always)]
pub fn ln(x: f32) -> f32 {
    let bits = x.to_bits();
    // x = m·2^e with m in [0.5, 1).
    let mut e = ((bits >> 23) & 0xff) as i32 - 126;
    let mut m = f32::from_bits((bits & 0x007f_ffff) | 0x3f00_0000);
    // m in [√½, √2) after the shift, as 1 + f.
    let small = m < std::f32::consts::FRAC_1_SQRT_2;
    e -= small as i32;
    m = if small { m + m } else { m } - 1.0;
    let z = m * m;
    let mut p = 7.037_683_6e-2_f32;
    p = p * m - 1.151_461_e-1;
    p = p * m + 1.167_699_9e-1;
    p = p * m - 1.242_014_1e-1;
    p = p * m + 1.424_932_3e-1;
    p = p * m - 1.666_805_8e-1;
    p = p * m + 2.000_071_4e-1;
    p = p * m - 2.499_999_4e-1;
    p = p * m + 3.333_333e-1;
    let ef = e as f32;
    let y = m * z * p + ef * LN2_LO - 0.5 * z;
    let r = m + y + ef * LN2_HI;
    let r = if x < 0.0 || x.is_nan() { f32::NAN } else { r };
    if x == f32::INFINITY { x } else { r }
}

/// ln(1 + x) for x ≥ 0, accurate for tiny x (the rounding of 1 + x is corrected for).
#[inline(always)]
pub fn log1p(x: f32) -> f32 {
    let u = 1.0 + x;
    // ln(u) − (u − 1 − x)/u: ln(1 + x) to first order in u's rounding error.
    let r = ln(u) - ((u - 1.0) - x) / u;
    if u == 1.0 { x } else { r }
}

/// softplus(x) = ln(1 + eˣ), stable for any x.
#[inline(always)]
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + log1p(exp(-x.abs()))
}

/// The logistic function 1 / (1 + e^(−x)).
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// tanh x: an odd polynomial below |x| = 0.625, 1 − 2/(e^(2|x|) + 1) above.
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    let a = x.abs();
    let z = x * x;
    let mut p = -5.704_988_7e-3_f32;
    p = p * z + 2.063_909e-2;
    p = p * z - 5.373_971_6e-2;
    p = p * z + 1.333_144_2e-1;
    p = p * z - 3.333_328e-1;
    let near = a + a * z * p;
    let far = 1.0 - 2.0 / (exp(a + a) + 1.0);
    let t = if a < 0.625 { near } else { far };
    if x.is_nan() { x } else { t.copysign(x) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Largest error over `xs` of `f` against `exact`, in units of f32's spacing at the exact
    /// value (absolute below `floor`).
    fn worst(xs: &[f32], f: fn(f32) -> f32, exact: fn(f64) -> f64, floor: f64) -> (f64, f32) {
        let mut w = (0.0, 0.0);
        for &x in xs {
            let (got, want) = (f(x) as f64, exact(x as f64));
            let ulp = (want.abs().max(floor) as f32).to_bits();
            let spacing = (f32::from_bits(ulp + 1) - f32::from_bits(ulp)) as f64;
            let err = (got - want).abs() / spacing;
            if err > w.0 {
                w = (err, x);
            }
        }
        w
    }

    fn grid(lo: f32, hi: f32, n: usize) -> Vec<f32> {
        (0..=n)
            .map(|k| lo + (hi - lo) * k as f32 / n as f32)
            .collect()
    }

    #[test]
    fn each_function_is_within_a_few_ulps_of_the_exact_value() {
        let wide = grid(-80.0, 80.0, 400_001);
        let e = worst(&wide, exp, f64::exp, 1e-30);
        assert!(e.0 <= 2.0, "exp: {} ulps at {}", e.0, e.1);
        let pos: Vec<f32> = (0..200_000)
            .map(|k| 10f32.powf(-30.0 + 60.0 * k as f32 / 200_000.0))
            .collect();
        let l = worst(&pos, ln, f64::ln, 1e-30);
        assert!(l.0 <= 2.0, "ln: {} ulps at {}", l.0, l.1);
        let unit: Vec<f32> = (0..200_000)
            .map(|k| 10f32.powf(-30.0 + 30.0 * k as f32 / 200_000.0))
            .collect();
        let p = worst(&unit, log1p, f64::ln_1p, 1e-30);
        assert!(p.0 <= 3.0, "log1p: {} ulps at {}", p.0, p.1);
        let t = worst(&grid(-12.0, 12.0, 400_001), tanh, f64::tanh, 1e-30);
        assert!(t.0 <= 3.0, "tanh: {} ulps at {}", t.0, t.1);
        let s = worst(
            &grid(-40.0, 40.0, 400_001),
            softplus,
            |x| x.exp().ln_1p(),
            1e-30,
        );
        assert!(s.0 <= 4.0, "softplus: {} ulps at {}", s.0, s.1);
        let g = worst(
            &grid(-40.0, 40.0, 400_001),
            sigmoid,
            |x| 1.0 / (1.0 + (-x).exp()),
            1e-30,
        );
        assert!(g.0 <= 3.0, "sigmoid: {} ulps at {}", g.0, g.1);
    }

    #[test]
    fn the_edges_of_the_ranges_are_what_libm_gives() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
        assert_eq!(ln(1.0), 0.0);
        assert!(ln(-1.0).is_nan() && ln(f32::NAN).is_nan());
        assert_eq!(ln(f32::INFINITY), f32::INFINITY);
        assert_eq!(log1p(0.0), 0.0);
        assert_eq!(log1p(1e-30), 1e-30);
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(30.0), 1.0);
        assert_eq!(tanh(-30.0), -1.0);
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(softplus(-200.0), 0.0);
        assert_eq!(softplus(200.0), 200.0);
        assert_eq!(sigmoid(-200.0), 0.0);
        assert_eq!(sigmoid(200.0), 1.0);
    }
}
