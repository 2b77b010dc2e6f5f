//! A fully connected network with ReLU hidden layers and a linear output, its parameters in one
//! flat vector (layer by layer: W as in×out row-major, then b), so that Adam, soft target
//! updates and checkpoints work on plain slices. Forward keeps the activations backward needs.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::gemm::{Epilogue, MatRef, Workspace, gemm};

/// A multilayer perceptron.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Layer widths, input first: [in, h1, h2, out].
    pub sizes: Vec<usize>,
    /// All weights and biases.
    pub params: Vec<f32>,
}

/// Activations of one forward pass, reused between calls.
#[derive(Debug, Clone, Default)]
pub struct MlpCache {
    /// acts[0] is the input; acts[l] the output of layer l (after ReLU for hidden layers).
    pub acts: Vec<Vec<f32>>,
    /// Batch size of the last forward pass.
    pub batch: usize,
    delta: [Vec<f32>; 2],
}

impl MlpCache {
    /// The output of the last forward pass (batch × out).
    pub fn output(&self) -> &[f32] {
        self.acts.last().map_or(&[], |v| &v[..])
    }

    /// The activations of only `rows` of the last forward pass, as if those rows alone had
    /// been the batch (for a backward pass over a subset).
    pub fn gather(&self, rows: &[usize], out: &mut MlpCache) {
        out.acts.resize(self.acts.len(), Vec::new());
        out.batch = rows.len();
        for (src, dst) in self.acts.iter().zip(out.acts.iter_mut()) {
            let w = src.len() / self.batch.max(1);
            dst.clear();
            for &r in rows {
                dst.extend_from_slice(&src[r * w..(r + 1) * w]);
            }
        }
    }
}

impl Mlp {
    /// A network with Glorot-uniform weights and zero biases, drawn from `rng`.
    pub fn new(sizes: &[usize], rng: &mut ChaCha8Rng) -> Self {
        let mut params = Vec::new();
        for w in sizes.windows(2) {
            let (i, o) = (w[0], w[1]);
            let limit = (6.0 / (i + o) as f64).sqrt() as f32;
            params.extend((0..i * o).map(|_| rng.random_range(-limit..limit)));
            params.extend(std::iter::repeat_n(0.0, o));
        }
        Mlp {
            sizes: sizes.to_vec(),
            params,
        }
    }

    /// Number of layers.
    pub fn layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// Input width.
    pub fn input(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn output(&self) -> usize {
        *self.sizes.last().expect("invariant: at least one layer")
    }

    /// Offsets of layer l's W and b in `params`.
    pub fn offsets(&self, l: usize) -> (usize, usize) {
        let mut off = 0;
        for w in self.sizes.windows(2).take(l) {
            off += w[0] * w[1] + w[1];
        }
        (off, off + self.sizes[l] * self.sizes[l + 1])
    }

    /// Forward pass of `batch` rows of `x` (batch × in); the output is `cache.output()`.
    pub fn forward(&self, x: &[f32], batch: usize, cache: &mut MlpCache, ws: &mut Workspace) {
        let layers = self.layers();
        cache.acts.resize(layers + 1, Vec::new());
        cache.batch = batch;
        cache.acts[0].clear();
        cache.acts[0].extend_from_slice(&x[..batch * self.input()]);
        for l in 0..layers {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (wo, bo) = self.offsets(l);
            let (before, after) = cache.acts.split_at_mut(l + 1);
            let out = &mut after[0];
            out.resize(batch * o, 0.0);
            let epi = if l + 1 < layers {
                Epilogue::BiasRelu(&self.params[bo..bo + o])
            } else {
                Epilogue::Bias(&self.params[bo..bo + o])
            };
            gemm(
                batch,
                o,
                i,
                MatRef::rows(&before[l], i),
                MatRef::rows(&self.params[wo..bo], o),
                out,
                false,
                epi,
                ws,
            );
        }
    }

    /// Backward pass from `dy` = dL/d(output) (batch × out) of the last forward pass. Writes
    /// dL/dparams into `grads` if given (same layout as `params`, overwritten); writes dL/dx
    /// into `dx` if given.
    pub fn backward(
        &self,
        cache: &mut MlpCache,
        dy: &[f32],
        mut grads: Option<&mut [f32]>,
        dx: Option<&mut [f32]>,
        ws: &mut Workspace,
    ) {
        let batch = cache.batch;
        let layers = self.layers();
        let mut delta = std::mem::take(&mut cache.delta);
        delta[0].clear();
        delta[0].extend_from_slice(&dy[..batch * self.output()]);
        let mut cur = 0;
        let mut dx = dx;
        for l in (0..layers).rev() {
            let (i, o) = (self.sizes[l], self.sizes[l + 1]);
            let (wo, bo) = self.offsets(l);
            let d = &delta[cur];
            if let Some(g) = grads.as_deref_mut() {
                // dW = hᵀ·δ, db = Σ_rows δ.
                gemm(
                    i,
                    o,
                    batch,
                    MatRef::t(&cache.acts[l], i),
                    MatRef::rows(d, o),
                    &mut g[wo..bo],
                    false,
                    Epilogue::None,
                    ws,
                );
                let gb = &mut g[bo..bo + o];
                gb.fill(0.0);
                for row in d.chunks_exact(o) {
                    gb.iter_mut().zip(row).for_each(|(a, b)| *a += b);
                }
            }
            if l == 0 && dx.is_none() {
                break;
            }
            // δ_prev = δ·Wᵀ, masked by ReLU for hidden inputs.
            let next = 1 - cur;
            let (da, db) = delta.split_at_mut(1);
            let (src, dst) = if cur == 0 {
                (&da[0], &mut db[0])
            } else {
                (&db[0], &mut da[0])
            };
            dst.resize(batch * i, 0.0);
            // ReLU backward is fused into the product: inputs of hidden layers that were ≤ 0
            // pass no gradient.
            let epi = if l > 0 {
                Epilogue::MaskBy(&cache.acts[l])
            } else {
                Epilogue::None
            };
            gemm(
                batch,
                i,
                o,
                MatRef::rows(src, o),
                MatRef::t(&self.params[wo..bo], o),
                dst,
                false,
                epi,
                ws,
            );
            if l == 0
                && let Some(dx) = dx.take()
            {
                dx[..batch * i].copy_from_slice(dst);
            }
            cur = next;
        }
        cache.delta = delta;
    }

    /// Polyak averaging: self ← (1 − τ)·self + τ·other.
    pub fn soft_update(&mut self, other: &Mlp, tau: f32) {
        for (t, s) in self.params.iter_mut().zip(&other.params) {
            *t += tau * (s - *t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// True if some hidden unit changes sign between the two perturbed networks.
    fn kinked(net: &Mlp, a: &Mlp, b: &Mlp, x: &[f32], batch: usize, ws: &mut Workspace) -> bool {
        let (mut ca, mut cb) = (MlpCache::default(), MlpCache::default());
        a.forward(x, batch, &mut ca, ws);
        b.forward(x, batch, &mut cb, ws);
        (1..net.layers()).any(|l| {
            ca.acts[l]
                .iter()
                .zip(&cb.acts[l])
                .any(|(p, q)| (*p > 0.0) != (*q > 0.0))
        })
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // p indexes both the network and its gradient
    fn gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let net = Mlp::new(&[3, 7, 5, 2], &mut rng);
        let batch = 4;
        let x: Vec<f32> = (0..batch * 3)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let wts: Vec<f32> = (0..batch * 2)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let mut ws = Workspace::default();
        let mut cache = MlpCache::default();
        // L = Σ wts ⊙ y, so dL/dy = wts.
        let loss = |n: &Mlp, x: &[f32], c: &mut MlpCache, ws: &mut Workspace| -> f64 {
            n.forward(x, batch, c, ws);
            c.output()
                .iter()
                .zip(&wts)
                .map(|(a, b)| (*a as f64) * (*b as f64))
                .sum()
        };
        loss(&net, &x, &mut cache, &mut ws);
        let mut grads = vec![0.0; net.params.len()];
        let mut dx = vec![0.0; batch * 3];
        net.backward(&mut cache, &wts, Some(&mut grads), Some(&mut dx), &mut ws);
        let h = 1e-3f32;
        let mut skipped = 0;
        for p in 0..net.params.len() {
            let (mut up, mut dn) = (net.clone(), net.clone());
            up.params[p] += h;
            dn.params[p] -= h;
            let fd = (loss(&up, &x, &mut cache, &mut ws) - loss(&dn, &x, &mut cache, &mut ws))
                / (2.0 * h as f64);
            // A ReLU kink within ±h makes the difference quotient meaningless: skip those.
            let kink = kinked(&net, &up, &dn, &x, batch, &mut ws);
            skipped += kink as usize;
            assert!(
                kink || (fd - grads[p] as f64).abs() < 2e-3,
                "param {p}: fd {fd} vs {}",
                grads[p]
            );
        }
        assert!(
            skipped * 10 < net.params.len(),
            "{skipped} of {} parameters sit on a kink",
            net.params.len()
        );
        for i in 0..x.len() {
            let (mut up, mut dn) = (x.clone(), x.clone());
            up[i] += h;
            dn[i] -= h;
            let fd = (loss(&net, &up, &mut cache, &mut ws) - loss(&net, &dn, &mut cache, &mut ws))
                / (2.0 * h as f64);
            assert!(
                (fd - dx[i] as f64).abs() < 2e-3,
                "input {i}: fd {fd} vs {}",
                dx[i]
            );
        }
    }
}
