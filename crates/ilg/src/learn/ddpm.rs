//! The noise schedule and samplers of Diffusion Policy, as Chi et al. 2023 configure
//! `diffusers`' schedulers: `squaredcos_cap_v2` betas (Nichol & Dhariwal 2021's cosine ᾱ, each β
//! capped at 0.999), ε-prediction, predicted clean samples clipped to [−1, 1];
//! DDPM (Ho et al. 2020) with the "fixed_small" variance, and DDIM (Song et al. 2021, η = 0,
//! ᾱ before the first step taken as 1) as the cheaper sampler. Coefficients in f64.

/// The forward process's ᾱ_k for k = 0 … steps − 1.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// β_k.
    pub betas: Vec<f64>,
    /// ᾱ_k = Π_{j ≤ k} (1 − β_j).
    pub alpha_bars: Vec<f64>,
}

impl Schedule {
    /// `diffusers`' `squaredcos_cap_v2` schedule of `steps` steps: β_k = min(1 − ᾱ(k+1)/ᾱ(k),
    /// 0.999) with ᾱ(t) = cos²((t/steps + 0.008)/1.008 · π/2).
    pub fn squaredcos_cap_v2(steps: usize) -> Self {
        let f = |t: f64| {
            ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        let n = steps as f64;
        let betas: Vec<f64> = (0..steps)
            .map(|k| (1.0 - f((k + 1) as f64 / n) / f(k as f64 / n)).min(0.999))
            .collect();
        let mut prod = 1.0;
        let alpha_bars = betas
            .iter()
            .map(|b| {
                prod *= 1.0 - b;
                prod
            })
            .collect();
        Schedule { betas, alpha_bars }
    }

    /// Diffusion steps of training.
    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// x_k = √ᾱ_k · x₀ + √(1 − ᾱ_k) · ε, elementwise.
    pub fn add_noise(&self, k: usize, x0: &[f32], eps: &[f32], out: &mut [f32]) {
        let a = self.alpha_bars[k];
        let (s, r) = (a.sqrt() as f32, (1.0 - a).sqrt() as f32);
        for ((o, &x), &e) in out.iter_mut().zip(x0).zip(eps) {
            *o = s * x + r * e;
        }
    }

    /// The diffusion steps a sampler of `n` steps visits, first to last (`diffusers`' spacing:
    /// DDPM k = (n − 1 − i) · steps/n, "leading" for DDIM too).
    pub fn timesteps(&self, n: usize) -> Vec<usize> {
        let ratio = self.steps() / n.clamp(1, self.steps());
        (0..self.steps() / ratio).rev().map(|i| i * ratio).collect()
    }

    /// The step before `k` in a sampler of `n` steps (None past the first).
    fn prev(&self, k: usize, n: usize) -> Option<usize> {
        k.checked_sub(self.steps() / n.clamp(1, self.steps()))
    }

    /// The predicted clean sample, clipped to [−1, 1].
    fn x0(a: f64, x: f32, eps: f32) -> f64 {
        ((x as f64 - (1.0 - a).sqrt() * eps as f64) / a.sqrt()).clamp(-1.0, 1.0)
    }

    /// One DDPM step from x_k (in place) given the predicted noise and fresh standard normal
    /// `z` (unused at k = 0), in a sampler of `n` steps.
    pub fn ddpm_step(&self, k: usize, n: usize, x: &mut [f32], eps: &[f32], z: &[f32]) {
        let a = self.alpha_bars[k];
        let a_prev = self.prev(k, n).map_or(1.0, |j| self.alpha_bars[j]);
        let (beta_prod, beta_prod_prev) = (1.0 - a, 1.0 - a_prev);
        let cur_alpha = a / a_prev;
        let cur_beta = 1.0 - cur_alpha;
        let c0 = a_prev.sqrt() * cur_beta / beta_prod;
        let cx = cur_alpha.sqrt() * beta_prod_prev / beta_prod;
        let sd = if k > 0 {
            (beta_prod_prev / beta_prod * cur_beta).max(1e-20).sqrt()
        } else {
            0.0
        };
        for ((x, &e), &z) in x.iter_mut().zip(eps).zip(z) {
            let mean = c0 * Self::x0(a, *x, e) + cx * *x as f64;
            *x = (mean + sd * z as f64) as f32;
        }
    }

    /// One deterministic DDIM step (η = 0) from x_k in place, in a sampler of `n` steps.
    pub fn ddim_step(&self, k: usize, n: usize, x: &mut [f32], eps: &[f32]) {
        let a = self.alpha_bars[k];
        let a_prev = self.prev(k, n).map_or(1.0, |j| self.alpha_bars[j]);
        for (x, &e) in x.iter_mut().zip(eps) {
            let x0 = Self::x0(a, *x, e);
            *x = (a_prev.sqrt() * x0 + (1.0 - a_prev).sqrt() * e as f64) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cosine_schedule_matches_diffusers() {
        // diffusers 0.30 DDPMScheduler(100, beta_schedule="squaredcos_cap_v2"): betas[0] =
        // 1 − cos²((0.01 + 0.008)/1.008·π/2)/cos²(0.008/1.008·π/2), computed here the same way
        // by hand; the last β hits the 0.999 cap; ᾱ falls monotonically to ≈ 0.
        let s = Schedule::squaredcos_cap_v2(100);
        let f = |t: f64| {
            ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        assert!((s.betas[0] - (1.0 - f(0.01) / f(0.0))).abs() < 1e-15);
        assert!((s.betas[0] - 6.3128e-4).abs() < 1e-7, "{}", s.betas[0]);
        assert_eq!(s.betas[99], 0.999);
        assert!(s.alpha_bars.windows(2).all(|w| w[1] < w[0]));
        assert!(s.alpha_bars[99] < 1e-6);
        assert_eq!(s.timesteps(100), (0..100).rev().collect::<Vec<_>>());
        assert_eq!(s.timesteps(10), vec![90, 80, 70, 60, 50, 40, 30, 20, 10, 0]);
    }

    #[test]
    fn with_the_true_noise_both_samplers_recover_the_clean_sample() {
        // If the network predicted the exact noise of x_k = √ᾱ x₀ + √(1−ᾱ) ε, DDIM lands on
        // x₀ exactly, and DDPM's last step (k = 0, no fresh noise) does too.
        let s = Schedule::squaredcos_cap_v2(100);
        let (x0, eps) = ([0.3f32, -0.7], [1.2f32, -0.4]);
        for n in [100, 10] {
            let mut x = [0.0f32; 2];
            let mut k = s.timesteps(n)[0];
            s.add_noise(k, &x0, &eps, &mut x);
            for &kk in &s.timesteps(n) {
                // The noise that makes x consistent with x₀ at step kk.
                let a = s.alpha_bars[kk];
                let e: Vec<f32> = x
                    .iter()
                    .zip(&x0)
                    .map(|(&x, &c)| ((x as f64 - a.sqrt() * c as f64) / (1.0 - a).sqrt()) as f32)
                    .collect();
                s.ddim_step(kk, n, &mut x, &e);
                k = kk;
            }
            assert_eq!(k, 0);
            for (a, b) in x.iter().zip(&x0) {
                assert!((a - b).abs() < 1e-4, "DDIM/{n}: {a} vs {b}");
            }
        }
        let mut x = [0.0f32; 2];
        s.add_noise(0, &x0, &eps, &mut x);
        s.ddpm_step(0, 100, &mut x, &eps, &[9.0, 9.0]);
        for (a, b) in x.iter().zip(&x0) {
            assert!((a - b).abs() < 1e-5, "DDPM at k = 0: {a} vs {b}");
        }
    }
}
