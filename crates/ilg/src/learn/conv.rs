//! The layers of Diffusion Policy's temporal U-Net (Chi et al. 2023, `conv1d_components.py`):
//! 1-D convolution (any kernel, stride and zero padding) as im2col + one matrix product, the
//! transposed convolution of its `Upsample1d` (kernel 4, stride 2, padding 1) as one product +
//! col2im, group normalisation (Wu & He 2018) and Mish (Misra 2019). Tensors are channels-last,
//! (batch, time, channel) row-major, so that batch × time is the rows of every product and the
//! channels its columns; the products run through `gemm`, so a bf16 workspace takes them to AMX.
//!
//! Weights: a convolution's are (kernel · in) × out row-major (row k·in + i holds the weights
//! from input channel i at kernel tap k), a transposed convolution's in × (kernel · out); biases
//! per output channel.

use super::gemm::{Epilogue, MatRef, Workspace, gemm};

/// The shape of a 1-D convolution (or of a transposed one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel taps.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding on each side.
    pub pad: usize,
}

impl ConvShape {
    /// A stride-1 convolution padded to keep the length (odd `k`).
    pub fn same(cin: usize, cout: usize, k: usize) -> Self {
        ConvShape {
            cin,
            cout,
            k,
            stride: 1,
            pad: k / 2,
        }
    }

    /// Output length of the convolution over `t_in` steps.
    pub fn t_out(&self, t_in: usize) -> usize {
        (t_in + 2 * self.pad - self.k) / self.stride + 1
    }

    /// Output length of the transposed convolution over `t_in` steps.
    pub fn t_out_transposed(&self, t_in: usize) -> usize {
        (t_in - 1) * self.stride + self.k - 2 * self.pad
    }

    /// Number of weights (biases not counted).
    pub fn weights(&self) -> usize {
        self.k * self.cin * self.cout
    }

    /// True if the convolution is a plain per-step linear map (no im2col needed).
    fn pointwise(&self) -> bool {
        self.k == 1 && self.stride == 1 && self.pad == 0
    }

    /// The input step read by output step `t` at tap `k`, if inside the input.
    #[inline(always)]
    fn tap(&self, t: usize, k: usize, t_in: usize) -> Option<usize> {
        (t * self.stride + k)
            .checked_sub(self.pad)
            .filter(|&i| i < t_in)
    }
}

/// Grows `v` to `n` floats (contents unspecified: every caller overwrites all of them).
fn room(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
    v.truncate(n);
}

/// y (b·t_out × cout) = conv(x) + bias, x being (b·t_in × cin); `col` keeps the im2col matrix
/// (b·t_out × k·cin) for the backward pass (left empty for a pointwise convolution).
#[allow(clippy::too_many_arguments)]
pub fn conv_forward(
    s: &ConvShape,
    x: &[f32],
    b: usize,
    t_in: usize,
    w: &[f32],
    bias: &[f32],
    col: &mut Vec<f32>,
    y: &mut Vec<f32>,
    ws: &mut Workspace,
) {
    let t_out = s.t_out(t_in);
    let (rows, kc) = (b * t_out, s.k * s.cin);
    room(y, rows * s.cout);
    let a = if s.pointwise() {
        col.clear();
        &x[..rows * s.cin]
    } else {
        room(col, rows * kc);
        for bi in 0..b {
            for t in 0..t_out {
                let row = &mut col[(bi * t_out + t) * kc..(bi * t_out + t + 1) * kc];
                for k in 0..s.k {
                    let dst = &mut row[k * s.cin..(k + 1) * s.cin];
                    match s.tap(t, k, t_in) {
                        Some(i) => dst.copy_from_slice(
                            &x[(bi * t_in + i) * s.cin..(bi * t_in + i + 1) * s.cin],
                        ),
                        None => dst.fill(0.0),
                    }
                }
            }
        }
        &col[..]
    };
    gemm(
        rows,
        s.cout,
        kc,
        MatRef::rows(a, kc),
        MatRef::rows(w, s.cout),
        y,
        false,
        Epilogue::Bias(bias),
        ws,
    );
}

/// Backward of [`conv_forward`]: adds the weight and bias gradients into `dw` and `db`, and, if
/// given, the input gradient into `dx` (b·t_in × cin). `x` and `col` are the forward's.
#[allow(clippy::too_many_arguments)]
pub fn conv_backward(
    s: &ConvShape,
    x: &[f32],
    col: &[f32],
    b: usize,
    t_in: usize,
    w: &[f32],
    dy: &[f32],
    dw: &mut [f32],
    db: &mut [f32],
    dx: Option<&mut [f32]>,
    dcol: &mut Vec<f32>,
    ws: &mut Workspace,
) {
    let t_out = s.t_out(t_in);
    let (rows, kc) = (b * t_out, s.k * s.cin);
    let a = if s.pointwise() {
        &x[..rows * s.cin]
    } else {
        col
    };
    gemm(
        kc,
        s.cout,
        rows,
        MatRef::t(a, kc),
        MatRef::rows(dy, s.cout),
        dw,
        true,
        Epilogue::None,
        ws,
    );
    column_sums(dy, s.cout, db);
    let Some(dx) = dx else { return };
    if s.pointwise() {
        gemm(
            rows,
            s.cin,
            s.cout,
            MatRef::rows(dy, s.cout),
            MatRef::t(w, s.cout),
            dx,
            true,
            Epilogue::None,
            ws,
        );
        return;
    }
    room(dcol, rows * kc);
    gemm(
        rows,
        kc,
        s.cout,
        MatRef::rows(dy, s.cout),
        MatRef::t(w, s.cout),
        dcol,
        false,
        Epilogue::None,
        ws,
    );
    for bi in 0..b {
        for t in 0..t_out {
            let row = &dcol[(bi * t_out + t) * kc..(bi * t_out + t + 1) * kc];
            for k in 0..s.k {
                if let Some(i) = s.tap(t, k, t_in) {
                    let dst = &mut dx[(bi * t_in + i) * s.cin..(bi * t_in + i + 1) * s.cin];
                    for (d, &g) in dst.iter_mut().zip(&row[k * s.cin..(k + 1) * s.cin]) {
                        *d += g;
                    }
                }
            }
        }
    }
}

/// Adds the column sums of `m` (rows × n) into `out`.
pub fn column_sums(m: &[f32], n: usize, out: &mut [f32]) {
    for row in m.chunks_exact(n) {
        for (o, &v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// y (b·t_out × cout) = transposed conv(x) + bias, x being (b·t_in × cin), t_out =
/// (t_in − 1)·stride + k − 2·pad; `z` keeps x·W (b·t_in × k·cout).
#[allow(clippy::too_many_arguments)]
pub fn conv_t_forward(
    s: &ConvShape,
    x: &[f32],
    b: usize,
    t_in: usize,
    w: &[f32],
    bias: &[f32],
    z: &mut Vec<f32>,
    y: &mut Vec<f32>,
    ws: &mut Workspace,
) {
    let t_out = s.t_out_transposed(t_in);
    let kc = s.k * s.cout;
    room(z, b * t_in * kc);
    gemm(
        b * t_in,
        kc,
        s.cin,
        MatRef::rows(x, s.cin),
        MatRef::rows(w, kc),
        z,
        false,
        Epilogue::None,
        ws,
    );
    room(y, b * t_out * s.cout);
    for bi in 0..b {
        for row in y[bi * t_out * s.cout..(bi + 1) * t_out * s.cout].chunks_exact_mut(s.cout) {
            row.copy_from_slice(bias);
        }
        for i in 0..t_in {
            let zr = &z[(bi * t_in + i) * kc..(bi * t_in + i + 1) * kc];
            for k in 0..s.k {
                let Some(t) = (i * s.stride + k).checked_sub(s.pad).filter(|&t| t < t_out) else {
                    continue;
                };
                let dst = &mut y[(bi * t_out + t) * s.cout..(bi * t_out + t + 1) * s.cout];
                for (d, &v) in dst.iter_mut().zip(&zr[k * s.cout..(k + 1) * s.cout]) {
                    *d += v;
                }
            }
        }
    }
}

/// Backward of [`conv_t_forward`]: adds into `dw`, `db` and `dx`.
#[allow(clippy::too_many_arguments)]
pub fn conv_t_backward(
    s: &ConvShape,
    x: &[f32],
    b: usize,
    t_in: usize,
    w: &[f32],
    dy: &[f32],
    dw: &mut [f32],
    db: &mut [f32],
    dx: &mut [f32],
    dz: &mut Vec<f32>,
    ws: &mut Workspace,
) {
    let t_out = s.t_out_transposed(t_in);
    let kc = s.k * s.cout;
    room(dz, b * t_in * kc);
    for bi in 0..b {
        for i in 0..t_in {
            let zr = &mut dz[(bi * t_in + i) * kc..(bi * t_in + i + 1) * kc];
            for k in 0..s.k {
                let dst = &mut zr[k * s.cout..(k + 1) * s.cout];
                match (i * s.stride + k).checked_sub(s.pad).filter(|&t| t < t_out) {
                    Some(t) => dst.copy_from_slice(
                        &dy[(bi * t_out + t) * s.cout..(bi * t_out + t + 1) * s.cout],
                    ),
                    None => dst.fill(0.0),
                }
            }
        }
    }
    column_sums(&dy[..b * t_out * s.cout], s.cout, db);
    gemm(
        s.cin,
        kc,
        b * t_in,
        MatRef::t(x, s.cin),
        MatRef::rows(dz, kc),
        dw,
        true,
        Epilogue::None,
        ws,
    );
    gemm(
        b * t_in,
        s.cin,
        kc,
        MatRef::rows(dz, kc),
        MatRef::t(w, kc),
        dx,
        true,
        Epilogue::None,
        ws,
    );
}

/// Group normalisation's ε (PyTorch's default).
pub const GN_EPS: f32 = 1e-5;

/// What group normalisation's backward pass needs from its forward pass.
#[derive(Debug, Clone, Default)]
pub struct NormCache {
    /// The normalised input, before scale and shift.
    pub xhat: Vec<f32>,
    /// 1 / √(var + ε) per (sample, group).
    pub rstd: Vec<f32>,
}

/// Group normalisation of x (b · t × c, channels in `groups` equal groups, statistics over the
/// group's channels and all t steps of one sample), then per-channel `gamma`, `beta`.
#[allow(clippy::too_many_arguments)]
pub fn group_norm_forward(
    x: &[f32],
    b: usize,
    t: usize,
    c: usize,
    groups: usize,
    gamma: &[f32],
    beta: &[f32],
    cache: &mut NormCache,
    y: &mut Vec<f32>,
) {
    let cg = c / groups;
    let n = (t * cg) as f32;
    room(&mut cache.xhat, b * t * c);
    room(&mut cache.rstd, b * groups);
    room(y, b * t * c);
    for bi in 0..b {
        let xs = &x[bi * t * c..(bi + 1) * t * c];
        for g in 0..groups {
            let (lo, hi) = (g * cg, (g + 1) * cg);
            let mean = xs
                .chunks_exact(c)
                .map(|r| r[lo..hi].iter().sum::<f32>())
                .sum::<f32>()
                / n;
            let var = xs
                .chunks_exact(c)
                .map(|r| {
                    r[lo..hi]
                        .iter()
                        .map(|&v| (v - mean) * (v - mean))
                        .sum::<f32>()
                })
                .sum::<f32>()
                / n;
            let rstd = 1.0 / (var + GN_EPS).sqrt();
            cache.rstd[bi * groups + g] = rstd;
            for ti in 0..t {
                let at = (bi * t + ti) * c;
                for ch in lo..hi {
                    let h = (x[at + ch] - mean) * rstd;
                    cache.xhat[at + ch] = h;
                    y[at + ch] = h * gamma[ch] + beta[ch];
                }
            }
        }
    }
}

/// Backward of [`group_norm_forward`]: writes dx, adds into `dgamma` and `dbeta`.
#[allow(clippy::too_many_arguments)]
pub fn group_norm_backward(
    dy: &[f32],
    cache: &NormCache,
    b: usize,
    t: usize,
    c: usize,
    groups: usize,
    gamma: &[f32],
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    dx: &mut Vec<f32>,
) {
    let cg = c / groups;
    let n = (t * cg) as f32;
    room(dx, b * t * c);
    for i in 0..b * t {
        let (dyr, hr) = (&dy[i * c..(i + 1) * c], &cache.xhat[i * c..(i + 1) * c]);
        for ch in 0..c {
            dgamma[ch] += dyr[ch] * hr[ch];
            dbeta[ch] += dyr[ch];
        }
    }
    for bi in 0..b {
        for g in 0..groups {
            let (lo, hi) = (g * cg, (g + 1) * cg);
            let (mut sum, mut dot) = (0.0f32, 0.0f32);
            for ti in 0..t {
                let at = (bi * t + ti) * c;
                for ch in lo..hi {
                    let d = dy[at + ch] * gamma[ch];
                    sum += d;
                    dot += d * cache.xhat[at + ch];
                }
            }
            let rstd = cache.rstd[bi * groups + g];
            for ti in 0..t {
                let at = (bi * t + ti) * c;
                for ch in lo..hi {
                    let d = dy[at + ch] * gamma[ch];
                    dx[at + ch] = rstd * (d - sum / n - cache.xhat[at + ch] * dot / n);
                }
            }
        }
    }
}

/// Mish: x · tanh(softplus(x)).
#[inline]
pub fn mish(x: f32) -> f32 {
    if x > 20.0 {
        return x;
    }
    let e = x.exp();
    let n = e * (e + 2.0);
    x * n / (n + 2.0)
}

/// d mish / dx.
#[inline]
pub fn mish_grad(x: f32) -> f32 {
    if x > 20.0 {
        return 1.0;
    }
    let e = x.exp();
    let n = e * (e + 2.0);
    let tsp = n / (n + 2.0);
    let sig = e / (1.0 + e);
    tsp + x * (1.0 - tsp * tsp) * sig
}

/// y = mish(x), elementwise.
pub fn mish_forward(x: &[f32], y: &mut Vec<f32>) {
    room(y, x.len());
    for (o, &v) in y.iter_mut().zip(x) {
        *o = mish(v);
    }
}

/// dy ← dy · mish'(x), elementwise (x the forward's input).
pub fn mish_backward(x: &[f32], dy: &mut [f32]) {
    for (d, &v) in dy.iter_mut().zip(x) {
        *d *= mish_grad(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rand_vec(n: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    /// The convolution straight from its definition.
    fn conv_naive(
        s: &ConvShape,
        x: &[f32],
        b: usize,
        t_in: usize,
        w: &[f32],
        bias: &[f32],
    ) -> Vec<f32> {
        let t_out = s.t_out(t_in);
        let mut y = vec![0.0; b * t_out * s.cout];
        for bi in 0..b {
            for t in 0..t_out {
                for o in 0..s.cout {
                    let mut acc = bias[o] as f64;
                    for k in 0..s.k {
                        let Some(i) = (t * s.stride + k).checked_sub(s.pad).filter(|&i| i < t_in)
                        else {
                            continue;
                        };
                        for c in 0..s.cin {
                            acc += x[(bi * t_in + i) * s.cin + c] as f64
                                * w[(k * s.cin + c) * s.cout + o] as f64;
                        }
                    }
                    y[(bi * t_out + t) * s.cout + o] = acc as f32;
                }
            }
        }
        y
    }

    #[test]
    fn convolution_matches_its_definition() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for s in [
            ConvShape::same(3, 5, 5),
            ConvShape {
                cin: 4,
                cout: 3,
                k: 3,
                stride: 2,
                pad: 1,
            },
            ConvShape {
                cin: 6,
                cout: 2,
                k: 1,
                stride: 1,
                pad: 0,
            },
        ] {
            let (b, t_in) = (2, 8);
            let x = rand_vec(b * t_in * s.cin, &mut rng);
            let w = rand_vec(s.weights(), &mut rng);
            let bias = rand_vec(s.cout, &mut rng);
            let (mut col, mut y) = (Vec::new(), Vec::new());
            conv_forward(
                &s,
                &x,
                b,
                t_in,
                &w,
                &bias,
                &mut col,
                &mut y,
                &mut Workspace::default(),
            );
            let want = conv_naive(&s, &x, b, t_in, &w, &bias);
            for (a, e) in y.iter().zip(&want) {
                assert!((a - e).abs() < 1e-5, "{s:?}: {a} vs {e}");
            }
        }
    }

    #[test]
    fn transposed_convolution_doubles_the_length_as_pytorchs() {
        // ConvTranspose1d(1, 1, 4, stride 2, padding 1), weights [1, 2, 3, 4], bias 0.5, on
        // [1, 10]: PyTorch's y[t] = b + Σ_i x[i]·w[t + 1 − 2i].
        let s = ConvShape {
            cin: 1,
            cout: 1,
            k: 4,
            stride: 2,
            pad: 1,
        };
        let (mut z, mut y) = (Vec::new(), Vec::new());
        conv_t_forward(
            &s,
            &[1.0, 10.0],
            1,
            2,
            &[1.0, 2.0, 3.0, 4.0],
            &[0.5],
            &mut z,
            &mut y,
            &mut Workspace::default(),
        );
        // t = 0: x0·w1; t = 1: x0·w2 + x1·w0; t = 2: x0·w3 + x1·w1; t = 3: x1·w2.
        assert_eq!(y, vec![2.5, 13.5, 24.5, 30.5]);
        assert_eq!(s.t_out_transposed(2), 4);
    }

    #[test]
    fn mish_and_its_gradient() {
        // mish(1) = tanh(ln(1 + e)) = 0.865098…
        assert!((mish(1.0) - 0.865_098_4).abs() < 1e-6);
        assert!((mish(-30.0)).abs() < 1e-9 && mish(30.0) == 30.0);
        for x in [-5.0f32, -1.0, -0.1, 0.0, 0.3, 2.0, 7.0] {
            let h = 1e-3;
            let fd = (mish(x + h) as f64 - mish(x - h) as f64) / (2.0 * h as f64);
            assert!(
                (fd - mish_grad(x) as f64).abs() < 1e-3,
                "x {x}: {fd} vs {}",
                mish_grad(x)
            );
        }
    }

    /// Central differences of a scalar loss L = Σ y·r against analytic gradients.
    fn check(analytic: &[f32], mut loss: impl FnMut(usize, f32) -> f64, what: &str) {
        for (i, &a) in analytic.iter().enumerate() {
            let h = 1e-2f32;
            let fd = (loss(i, h) - loss(i, -h)) / (2.0 * h as f64);
            let tol = 2e-3 * (1.0 + fd.abs());
            assert!(
                (fd - a as f64).abs() < tol,
                "{what}[{i}]: finite difference {fd} vs {a}"
            );
        }
    }

    /// Checks the gradients of f(a₀, a₁, a₂) with respect to each argument by central
    /// differences.
    fn check_args(
        f: impl Fn(&[f32], &[f32], &[f32]) -> f64,
        args: [&[f32]; 3],
        grads: [&[f32]; 3],
        names: [&str; 3],
    ) {
        for k in 0..3 {
            let loss = |i: usize, h: f32| {
                let mut a = args.map(|v| v.to_vec());
                a[k][i] += h;
                f(&a[0], &a[1], &a[2])
            };
            check(grads[k], loss, names[k]);
        }
    }

    #[test]
    fn convolution_gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for s in [
            ConvShape::same(3, 4, 5),
            ConvShape {
                cin: 3,
                cout: 2,
                k: 3,
                stride: 2,
                pad: 1,
            },
            ConvShape {
                cin: 3,
                cout: 2,
                k: 1,
                stride: 1,
                pad: 0,
            },
        ] {
            let (b, t_in) = (2, 6);
            let x = rand_vec(b * t_in * s.cin, &mut rng);
            let w = rand_vec(s.weights(), &mut rng);
            let bias = rand_vec(s.cout, &mut rng);
            let r = rand_vec(b * s.t_out(t_in) * s.cout, &mut rng);
            let mut ws = Workspace::default();
            let f = |x: &[f32], w: &[f32], bias: &[f32]| -> f64 {
                let (mut col, mut y) = (Vec::new(), Vec::new());
                conv_forward(
                    &s,
                    x,
                    b,
                    t_in,
                    w,
                    bias,
                    &mut col,
                    &mut y,
                    &mut Workspace::default(),
                );
                y.iter().zip(&r).map(|(a, b)| (a * b) as f64).sum()
            };
            let (mut col, mut y) = (Vec::new(), Vec::new());
            conv_forward(&s, &x, b, t_in, &w, &bias, &mut col, &mut y, &mut ws);
            let (mut dw, mut db, mut dx) =
                (vec![0.0; w.len()], vec![0.0; s.cout], vec![0.0; x.len()]);
            conv_backward(
                &s,
                &x,
                &col,
                b,
                t_in,
                &w,
                &r,
                &mut dw,
                &mut db,
                Some(&mut dx),
                &mut Vec::new(),
                &mut ws,
            );
            check_args(f, [&x, &w, &bias], [&dx, &dw, &db], ["dx", "dw", "db"]);
        }
    }

    #[test]
    fn transposed_convolution_gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = ConvShape {
            cin: 3,
            cout: 2,
            k: 4,
            stride: 2,
            pad: 1,
        };
        let (b, t_in) = (2, 3);
        let x = rand_vec(b * t_in * s.cin, &mut rng);
        let w = rand_vec(s.weights(), &mut rng);
        let bias = rand_vec(s.cout, &mut rng);
        let r = rand_vec(b * s.t_out_transposed(t_in) * s.cout, &mut rng);
        let f = |x: &[f32], w: &[f32], bias: &[f32]| -> f64 {
            let (mut z, mut y) = (Vec::new(), Vec::new());
            conv_t_forward(
                &s,
                x,
                b,
                t_in,
                w,
                bias,
                &mut z,
                &mut y,
                &mut Workspace::default(),
            );
            y.iter().zip(&r).map(|(a, b)| (a * b) as f64).sum()
        };
        let (mut dw, mut db, mut dx) = (vec![0.0; w.len()], vec![0.0; s.cout], vec![0.0; x.len()]);
        let mut ws = Workspace::default();
        conv_t_backward(
            &s,
            &x,
            b,
            t_in,
            &w,
            &r,
            &mut dw,
            &mut db,
            &mut dx,
            &mut Vec::new(),
            &mut ws,
        );
        check_args(f, [&x, &w, &bias], [&dx, &dw, &db], ["dx", "dw", "db"]);
    }

    #[test]
    fn group_norm_normalises_and_its_gradients_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (b, t, c, groups) = (2, 3, 4, 2);
        let x = rand_vec(b * t * c, &mut rng);
        let gamma = rand_vec(c, &mut rng);
        let beta = rand_vec(c, &mut rng);
        let r = rand_vec(b * t * c, &mut rng);
        let mut cache = NormCache::default();
        let mut y = Vec::new();
        group_norm_forward(
            &x, b, t, c, groups, &[1.0; 4], &[0.0; 4], &mut cache, &mut y,
        );
        // Each (sample, group) block has mean 0 and variance ≈ 1.
        let block: Vec<f32> = (0..t)
            .flat_map(|ti| y[ti * c..ti * c + 2].to_vec())
            .collect();
        let mean = block.iter().sum::<f32>() / 6.0;
        let var = block.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / 6.0;
        assert!(
            mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-3,
            "{mean} {var}"
        );
        let f = |x: &[f32], gamma: &[f32], beta: &[f32]| -> f64 {
            let (mut cache, mut y) = (NormCache::default(), Vec::new());
            group_norm_forward(x, b, t, c, groups, gamma, beta, &mut cache, &mut y);
            y.iter().zip(&r).map(|(a, b)| (a * b) as f64).sum()
        };
        group_norm_forward(&x, b, t, c, groups, &gamma, &beta, &mut cache, &mut y);
        let (mut dg, mut db, mut dx) = (vec![0.0; c], vec![0.0; c], Vec::new());
        group_norm_backward(
            &r, &cache, b, t, c, groups, &gamma, &mut dg, &mut db, &mut dx,
        );
        check_args(
            f,
            [&x, &gamma, &beta],
            [&dx, &dg, &db],
            ["dx", "dgamma", "dbeta"],
        );
    }
}
