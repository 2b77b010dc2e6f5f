//! Adam (Kingma & Ba), as optax applies it: bias-corrected moments, ε outside the square root.

use serde::{Deserialize, Serialize};

/// Adam's state for one flat parameter vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator floor.
    pub eps: f32,
    /// Steps taken.
    pub t: u64,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

impl Adam {
    /// Adam for `n` parameters with learning rate `lr` and the usual (0.9, 0.999, 1e-8).
    pub fn new(n: usize, lr: f32) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// One descent step on `params` along `grads`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        self.t += 1;
        let t = self.t.min(i32::MAX as u64) as i32;
        let c = (1.0 - self.beta1.powi(t), 1.0 - self.beta2.powi(t));
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU supports AVX-512F (checked at run time).
            unsafe { step_avx512(self, params, grads, c) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked at run time).
            unsafe { step_avx2(self, params, grads, c) };
            return;
        }
        step_impl(self, params, grads, c);
    }
}

/// The same loop compiled for AVX2 (8 lanes; CPUs without AVX-512). No FMA contraction is
/// allowed in Rust, so every path gives the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn step_avx2(a: &mut Adam, params: &mut [f32], grads: &[f32], c: (f32, f32)) {
    step_impl(a, params, grads, c)
}

/// The same loop compiled for AVX-512 (16 lanes instead of SSE's 4).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn step_avx512(a: &mut Adam, params: &mut [f32], grads: &[f32], c: (f32, f32)) {
    step_impl(a, params, grads, c)
}

#[inline(always)]
fn step_impl(a: &mut Adam, params: &mut [f32], grads: &[f32], (c1, c2): (f32, f32)) {
    let (b1, b2, lr, eps) = (a.beta1, a.beta2, a.lr, a.eps);
    for (((p, g), m), v) in params
        .iter_mut()
        .zip(grads)
        .zip(a.m.iter_mut())
        .zip(a.v.iter_mut())
    {
        *m = b1 * *m + (1.0 - b1) * g;
        *v = b2 * *v + (1.0 - b2) * g * g;
        let mh = *m / c1;
        let vh = *v / c2;
        *p -= lr * mh / (vh.sqrt() + eps);
    }
}
