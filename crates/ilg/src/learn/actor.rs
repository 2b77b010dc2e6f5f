//! The tanh-squashed Gaussian actor (`rce.md`): obs → MLP → (mean μ, pre-std ρ);
//! σ = 1e-3 + softplus(ρ); a = tanh(μ + σ·ε) with ε ~ N(0, I) (reparameterised);
//! log π(a|s) = Σ [−ε²/2 − ln σ − ln(2π)/2 − ln(1 − tanh²(u))].

use super::gemm::Workspace;
use super::mlp::{Mlp, MlpCache};
use super::vmath;

/// Floor of the standard deviation.
pub const MIN_STD: f32 = 1e-3;

/// A sampled batch of actions with what the backward pass needs.
#[derive(Debug, Clone, Default)]
pub struct ActorSample {
    /// Actions (batch × A), in (−1, 1).
    pub action: Vec<f32>,
    /// log π(a|s) per row.
    pub log_prob: Vec<f32>,
    /// The network's activations.
    pub cache: MlpCache,
    sigma: Vec<f32>,
    noise: Vec<f32>,
    dout: Vec<f32>,
    /// Per element: the pre-squash u, then its log-density term (scratch).
    u: Vec<f32>,
}

/// ln(1 − tanh²(u)) = 2·(ln 2 − u − softplus(−2u)), stable for large |u|.
#[inline(always)]
fn log1m_tanh2(u: f32) -> f32 {
    2.0 * (std::f32::consts::LN_2 - u - vmath::softplus(-2.0 * u))
}

/// The actor network, output 2·A (means, then pre-stds).
pub fn sample(
    net: &Mlp,
    obs: &[f32],
    batch: usize,
    noise: &[f32],
    out: &mut ActorSample,
    ws: &mut Workspace,
) {
    let ad = net.output() / 2;
    net.forward(obs, batch, &mut out.cache, ws);
    out.action.resize(batch * ad, 0.0);
    out.log_prob.resize(batch, 0.0);
    out.sigma.resize(batch * ad, 0.0);
    out.noise.clear();
    out.noise.extend_from_slice(&noise[..batch * ad]);
    let half_ln_2pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
    let y = out.cache.output();
    // Gathered into flat arrays first, so each pass over the elements vectorises (the
    // functions are vmath's branch-free ones).
    out.u.resize(batch * ad, 0.0);
    for ((sig, u), row) in out
        .sigma
        .chunks_exact_mut(ad)
        .zip(out.u.chunks_exact_mut(ad))
        .zip(y.chunks_exact(2 * ad))
    {
        u.copy_from_slice(&row[..ad]);
        sig.copy_from_slice(&row[ad..]);
    }
    for ((sig, u), &e) in out.sigma.iter_mut().zip(out.u.iter_mut()).zip(&out.noise) {
        *sig = MIN_STD + vmath::softplus(*sig);
        *u += *sig * e;
    }
    for (((a, u), &sig), &e) in out
        .action
        .iter_mut()
        .zip(out.u.iter_mut())
        .zip(&out.sigma)
        .zip(&out.noise)
    {
        *a = vmath::tanh(*u);
        *u = -0.5 * e * e - vmath::ln(sig) - half_ln_2pi - log1m_tanh2(*u);
    }
    for (lp, terms) in out.log_prob.iter_mut().zip(out.u.chunks_exact(ad)) {
        *lp = terms.iter().sum();
    }
}

/// Backward from dL/da (batch × A) and dL/dlogπ (batch): writes dL/dparams into `grads`.
pub fn backward(
    net: &Mlp,
    s: &mut ActorSample,
    d_action: &[f32],
    d_log_prob: &[f32],
    grads: &mut [f32],
    ws: &mut Workspace,
) {
    let ad = net.output() / 2;
    let batch = s.cache.batch;
    let mut dout = std::mem::take(&mut s.dout);
    dout.resize(batch * 2 * ad, 0.0);
    {
        let y = s.cache.output();
        for b in 0..batch {
            let gl = d_log_prob[b];
            for i in 0..ad {
                let k = b * ad + i;
                let (a, sigma, e) = (s.action[k], s.sigma[k], s.noise[k]);
                let rho = y[b * 2 * ad + ad + i];
                // d(−ln(1 − tanh² u))/du = 2 tanh u.
                let du = d_action[k] * (1.0 - a * a) + gl * 2.0 * a;
                let dsigma = du * e - gl / sigma;
                dout[b * 2 * ad + i] = du;
                dout[b * 2 * ad + ad + i] = dsigma * vmath::sigmoid(rho);
            }
        }
    }
    net.backward(&mut s.cache, &dout, Some(grads), None, ws);
    s.dout = dout;
}

/// The deterministic action tanh(μ) for one observation, written into `action`.
pub fn act_mean(
    net: &Mlp,
    obs: &[f32],
    cache: &mut MlpCache,
    ws: &mut Workspace,
    action: &mut [f32],
) {
    let ad = net.output() / 2;
    net.forward(obs, 1, cache, ws);
    for (a, mu) in action.iter_mut().zip(&cache.output()[..ad]) {
        *a = mu.tanh();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn log_prob_matches_the_density_of_the_squashed_gaussian() {
        // One unit: compare with the change-of-variables density computed directly.
        let (mu, sigma, e) = (0.3f32, 0.7f32, -0.4f32);
        let u = mu + sigma * e;
        let direct = -0.5 * e * e
            - sigma.ln()
            - 0.5 * (2.0 * std::f32::consts::PI).ln()
            - (1.0 - u.tanh().powi(2)).ln();
        let mut s = 0.0f32;
        s += -0.5 * e * e - sigma.ln() - 0.5 * (2.0 * std::f32::consts::PI).ln() - log1m_tanh2(u);
        assert!((s - direct).abs() < 1e-5);
        assert!(log1m_tanh2(30.0).is_finite() && log1m_tanh2(-30.0).is_finite());
    }

    /// `sample`'s actions and log-probabilities are the formulas of the module's doc, computed
    /// here in f64 with the standard library's functions, from the network's own outputs.
    #[test]
    fn samples_are_the_squashed_gaussian_of_the_network_outputs() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (od, ad, batch) = (5, 7, 33);
        let net = Mlp::new(&[od, 16, 2 * ad], &mut rng);
        let obs: Vec<f32> = (0..batch * od)
            .map(|_| rng.random_range(-3.0..3.0))
            .collect();
        let noise: Vec<f32> = (0..batch * ad)
            .map(|_| rng.random_range(-3.0..3.0))
            .collect();
        let (mut ws, mut s) = (Workspace::default(), ActorSample::default());
        sample(&net, &obs, batch, &noise, &mut s, &mut ws);
        let y = s.cache.output().to_vec();
        for b in 0..batch {
            let mut lp = 0.0f64;
            for i in 0..ad {
                let (mu, rho) = (y[b * 2 * ad + i] as f64, y[b * 2 * ad + ad + i] as f64);
                let sigma = MIN_STD as f64 + rho.exp().ln_1p();
                let e = noise[b * ad + i] as f64;
                let u = mu + sigma * e;
                let a = s.action[b * ad + i] as f64;
                assert!(
                    (a - u.tanh()).abs() < 1e-6,
                    "row {b}, {i}: {a} vs {}",
                    u.tanh()
                );
                lp += -0.5 * e * e
                    - sigma.ln()
                    - 0.5 * (2.0 * std::f64::consts::PI).ln()
                    - (1.0 - u.tanh().powi(2)).ln();
            }
            let got = s.log_prob[b] as f64;
            assert!(
                (got - lp).abs() < 1e-4 * lp.abs().max(1.0),
                "row {b}: {got} vs {lp}"
            );
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // p indexes both the network and its gradient
    fn gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let net = Mlp::new(&[3, 8, 8, 4], &mut rng);
        let batch = 3;
        let obs: Vec<f32> = (0..batch * 3)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let noise: Vec<f32> = (0..batch * 2)
            .map(|_| rng.random_range(-1.5..1.5))
            .collect();
        let wa: Vec<f32> = (0..batch * 2)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let wl: Vec<f32> = (0..batch).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut ws = Workspace::default();
        let mut s = ActorSample::default();
        let loss = |n: &Mlp, s: &mut ActorSample, ws: &mut Workspace| -> f64 {
            sample(n, &obs, batch, &noise, s, ws);
            let la: f64 = s.action.iter().zip(&wa).map(|(a, w)| (a * w) as f64).sum();
            la + s
                .log_prob
                .iter()
                .zip(&wl)
                .map(|(l, w)| (l * w) as f64)
                .sum::<f64>()
        };
        loss(&net, &mut s, &mut ws);
        let mut grads = vec![0.0; net.params.len()];
        backward(&net, &mut s, &wa, &wl, &mut grads, &mut ws);
        let h = 1e-3;
        for p in 0..net.params.len() {
            let (mut up, mut dn) = (net.clone(), net.clone());
            up.params[p] += h;
            dn.params[p] -= h;
            let fd = (loss(&up, &mut s, &mut ws) - loss(&dn, &mut s, &mut ws)) / (2.0 * h as f64);
            let g = grads[p] as f64;
            assert!(
                (fd - g).abs() <= 3e-3 * (1.0 + g.abs()),
                "param {p}: fd {fd} vs {g}"
            );
        }
    }
}
