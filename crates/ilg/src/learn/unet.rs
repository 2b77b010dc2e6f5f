//! Diffusion Policy's noise-prediction network: the conditional temporal U-Net of Chi et al.
//! 2023 (`ConditionalUnet1D` in `diffusion_policy/model/diffusion/conditional_unet1d.py`, with
//! `cond_predict_scale`, the observation as global condition), on the layers of `conv.rs`.
//!
//! - The diffusion step k: sinusoidal embedding (dim d) → Linear(d, 4d) → Mish → Linear(4d, d);
//!   the condition c = [that embedding, the flattened observations].
//! - A residual block (in → out): Conv1dBlock(in, out) = conv k → GroupNorm → Mish; FiLM with
//!   per-channel scale and bias from Linear(Mish(c)); Conv1dBlock(out, out); plus the input
//!   (through a 1×1 convolution if in ≠ out).
//! - Down path over `down_dims` d₀ < d₁ < …: two residual blocks per level, the second's output
//!   kept as a skip, then a stride-2 convolution (kernel 3) except after the last level; two
//!   residual blocks in the middle; up path: per level the skip concatenated after the current
//!   features, two residual blocks, a transposed convolution (kernel 4, stride 2) doubling the
//!   length; then Conv1dBlock(d₀, d₀) and a 1×1 convolution to the action width. As in Chi's
//!   code, the first level's skip is never used (the up path pops one fewer).
//!
//! All parameters live in one flat vector (so Adam, EMA and checkpoints work on slices), and
//! all FiLM layers are one matrix: every block reads its columns of Mish(c)·W_film.
//! Initialisation is PyTorch's default (U(±1/√fan_in) for weights and biases; group norm 1, 0).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::conv::{
    ConvShape, NormCache, column_sums, conv_backward, conv_forward, conv_t_backward,
    conv_t_forward, group_norm_backward, group_norm_forward, mish, mish_backward, mish_grad,
};
use super::gemm::{Epilogue, MatRef, Workspace, gemm};

/// The sizes of a U-Net.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct UnetShape {
    /// Action components per step (the sequence's channels).
    pub act_dim: usize,
    /// Width of the global condition (observation steps × observation width).
    pub cond_dim: usize,
    /// Width of the diffusion-step embedding.
    pub step_embed: usize,
    /// Channels per level of the down path.
    pub down_dims: Vec<usize>,
    /// Kernel taps of the residual blocks' convolutions.
    pub kernel: usize,
    /// Groups of the group normalisations.
    pub groups: usize,
}

/// The largest width (channels, condition, embedding, kernel taps) a shape may have: far above
/// any network that trains on a CPU, far below sizes whose products overflow.
const MAX_WIDTH: usize = 1 << 20;

impl UnetShape {
    /// Why this shape cannot run sequences of `horizon` steps, if it cannot.
    pub fn check(&self, horizon: usize) -> Result<(), String> {
        if self.down_dims.is_empty() {
            return Err("down_dims must name at least one level".into());
        }
        let widths = [
            ("act_dim", self.act_dim),
            ("cond_dim", self.cond_dim),
            ("step_embed", self.step_embed),
            ("kernel", self.kernel),
        ];
        let down = self.down_dims.iter().map(|&d| ("down_dims entry", d));
        if let Some((name, w)) = widths
            .into_iter()
            .chain(down)
            .find(|&(_, w)| w == 0 || w > MAX_WIDTH)
        {
            return Err(format!("{name} must be 1 to {MAX_WIDTH}, not {w}"));
        }
        if self.kernel.is_multiple_of(2) {
            return Err(format!("kernel must be odd, not {}", self.kernel));
        }
        if self.step_embed < 4 || !self.step_embed.is_multiple_of(2) {
            return Err(format!(
                "step_embed must be even and at least 4, not {}",
                self.step_embed
            ));
        }
        if let Some(d) = self
            .down_dims
            .iter()
            .find(|&&d| d == 0 || !d.is_multiple_of(self.groups))
        {
            return Err(format!(
                "every down_dims entry must be a positive multiple of groups ({}), not {d}",
                self.groups
            ));
        }
        let levels = self.down_dims.len() - 1;
        if levels >= usize::BITS as usize - 1 || !horizon.is_multiple_of(1usize << levels) {
            return Err(format!(
                "the horizon ({horizon}) must be divisible by 2^{levels} (one halving per level \
                 of down_dims after the first)"
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Lin {
    i: usize,
    o: usize,
    w: usize,
}

impl Lin {
    fn b(&self) -> usize {
        self.w + self.i * self.o
    }
}

#[derive(Debug, Clone, Copy)]
struct Conv {
    s: ConvShape,
    w: usize,
}

impl Conv {
    fn b(&self) -> usize {
        self.w + self.s.weights()
    }
    fn weights<'a>(&self, p: &'a [f32]) -> (&'a [f32], &'a [f32]) {
        let b = self.b();
        (&p[self.w..b], &p[b..b + self.s.cout])
    }
    fn grads<'a>(&self, g: &'a mut [f32]) -> (&'a mut [f32], &'a mut [f32]) {
        g[self.w..self.b() + self.s.cout].split_at_mut(self.s.weights())
    }
}

#[derive(Debug, Clone, Copy)]
struct Norm {
    c: usize,
    groups: usize,
    g: usize,
}

/// Conv → GroupNorm → Mish.
#[derive(Debug, Clone, Copy)]
struct Block {
    conv: Conv,
    norm: Norm,
}

#[derive(Debug, Clone, Copy)]
struct Res {
    b1: Block,
    b2: Block,
    /// First of this block's 2·out columns of the FiLM output (scale, then bias).
    film: usize,
    res: Option<Conv>,
}

impl Res {
    fn cin(&self) -> usize {
        self.b1.conv.s.cin
    }
    fn cout(&self) -> usize {
        self.b1.conv.s.cout
    }
}

#[derive(Debug, Clone)]
struct Level {
    r1: Res,
    r2: Res,
    /// Down path: the stride-2 convolution; up path: the transposed convolution.
    resample: Option<Conv>,
}

#[derive(Debug, Clone)]
struct Layout {
    step1: Lin,
    step2: Lin,
    film: Lin,
    down: Vec<Level>,
    mid: Vec<Res>,
    up: Vec<Level>,
    fin: Block,
    out: Conv,
}

/// Hands out parameter ranges, initialising them as PyTorch does.
/// Without an RNG it only counts (to size a network before allocating it).
struct Alloc<'a> {
    params: Vec<f32>,
    len: usize,
    rng: Option<&'a mut ChaCha8Rng>,
}

impl Alloc<'_> {
    fn uniform(&mut self, n: usize, fan_in: usize) -> usize {
        let at = self.len;
        self.len = self.len.saturating_add(n);
        if let Some(rng) = self.rng.as_deref_mut() {
            let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
            self.params
                .extend((0..n).map(|_| rng.random_range(-bound..bound)));
        }
        at
    }
    fn constant(&mut self, n: usize, v: f32) -> usize {
        let at = self.len;
        self.len = self.len.saturating_add(n);
        if self.rng.is_some() {
            self.params.extend(std::iter::repeat_n(v, n));
        }
        at
    }
    fn lin(&mut self, i: usize, o: usize) -> Lin {
        let w = self.uniform(i * o, i);
        self.uniform(o, i);
        Lin { i, o, w }
    }
    fn conv(&mut self, s: ConvShape) -> Conv {
        let w = self.uniform(s.weights(), s.cin * s.k);
        self.uniform(s.cout, s.cin * s.k);
        Conv { s, w }
    }
    /// PyTorch's ConvTranspose1d takes fan_in from its weight's second axis: out · k.
    fn conv_t(&mut self, s: ConvShape) -> Conv {
        let w = self.uniform(s.weights(), s.cout * s.k);
        self.uniform(s.cout, s.cout * s.k);
        Conv { s, w }
    }
    fn norm(&mut self, c: usize, groups: usize) -> Norm {
        let g = self.constant(c, 1.0);
        self.constant(c, 0.0);
        Norm { c, groups, g }
    }
    fn block(&mut self, cin: usize, cout: usize, k: usize, groups: usize) -> Block {
        Block {
            conv: self.conv(ConvShape::same(cin, cout, k)),
            norm: self.norm(cout, groups),
        }
    }
}

/// The noise-prediction network.
#[derive(Debug, Clone)]
pub struct Unet {
    /// Its sizes.
    pub shape: UnetShape,
    /// All weights, biases and norm parameters.
    pub params: Vec<f32>,
    layout: Layout,
}

/// What one residual block's backward pass needs.
#[derive(Debug, Clone, Default)]
struct ResCache {
    x: Vec<f32>,
    b1: BlockCache,
    f: Vec<f32>,
    b2: BlockCache,
    rcol: Vec<f32>,
    out: Vec<f32>,
}

#[derive(Debug, Clone, Default)]
struct BlockCache {
    col: Vec<f32>,
    h: Vec<f32>,
    pre: Vec<f32>,
    norm: NormCache,
    out: Vec<f32>,
}

/// The activations of one forward pass, reused between calls.
#[derive(Debug, Clone, Default)]
pub struct UnetCache {
    b: usize,
    emb0: Vec<f32>,
    l1: Vec<f32>,
    m1: Vec<f32>,
    gf: Vec<f32>,
    mg: Vec<f32>,
    film: Vec<f32>,
    down: Vec<(ResCache, ResCache, Vec<f32>, Vec<f32>)>,
    mid: Vec<ResCache>,
    up: Vec<(ResCache, ResCache, Vec<f32>, Vec<f32>)>,
    fin_in: Vec<f32>,
    fin: BlockCache,
    out: Vec<f32>,
    scratch: Scratch,
}

impl UnetCache {
    /// The predicted noise of the last forward pass (batch × horizon × act_dim).
    pub fn output(&self) -> &[f32] {
        &self.out
    }
}

#[derive(Debug, Clone, Default)]
struct Scratch {
    d: Vec<f32>,
    dh: Vec<f32>,
    dcol: Vec<f32>,
    df: Vec<f32>,
    da: Vec<f32>,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    skips: Vec<Vec<f32>>,
    dfilm: Vec<f32>,
}

/// Resizes `v` to `n` zeros.
fn zeros(v: &mut Vec<f32>, n: usize) {
    v.clear();
    v.resize(n, 0.0);
}

/// The sinusoidal embedding of diffusion step `k` (Chi's `SinusoidalPosEmb`): sin, then cos, of
/// k·10000^(−j/(d/2 − 1)) for j < d/2.
pub fn step_embedding(k: f32, d: usize, out: &mut [f32]) {
    let half = d / 2;
    let scale = (10000f64).ln() / (half as f64 - 1.0).max(1.0);
    for j in 0..half {
        let a = k as f64 * (-(j as f64) * scale).exp();
        out[j] = a.sin() as f32;
        out[half + j] = a.cos() as f32;
    }
}

impl Block {
    fn forward(
        &self,
        p: &[f32],
        x: &[f32],
        b: usize,
        t: usize,
        c: &mut BlockCache,
        ws: &mut Workspace,
    ) {
        let (w, bias) = self.conv.weights(p);
        conv_forward(&self.conv.s, x, b, t, w, bias, &mut c.col, &mut c.h, ws);
        let n = self.norm;
        group_norm_forward(
            &c.h,
            b,
            t,
            n.c,
            n.groups,
            &p[n.g..n.g + n.c],
            &p[n.g + n.c..n.g + 2 * n.c],
            &mut c.norm,
            &mut c.pre,
        );
        c.out.clear();
        c.out.extend(c.pre.iter().map(|&v| mish(v)));
    }

    /// dout → adds the parameter gradients into `g` and (if given) the input gradient into `dx`.
    #[allow(clippy::too_many_arguments)]
    fn backward(
        &self,
        p: &[f32],
        g: &mut [f32],
        x: &[f32],
        c: &BlockCache,
        b: usize,
        t: usize,
        dout: &[f32],
        dx: Option<&mut [f32]>,
        s: &mut Scratch,
        ws: &mut Workspace,
    ) {
        s.d.clear();
        s.d.extend_from_slice(dout);
        mish_backward(&c.pre, &mut s.d);
        let n = self.norm;
        let (dgamma, dbeta) = g[n.g..n.g + 2 * n.c].split_at_mut(n.c);
        group_norm_backward(
            &s.d,
            &c.norm,
            b,
            t,
            n.c,
            n.groups,
            &p[n.g..n.g + n.c],
            dgamma,
            dbeta,
            &mut s.dh,
        );
        let (w, _) = self.conv.weights(p);
        let (dw, db) = self.conv.grads(g);
        conv_backward(
            &self.conv.s,
            x,
            &c.col,
            b,
            t,
            w,
            &s.dh,
            dw,
            db,
            dx,
            &mut s.dcol,
            ws,
        );
    }
}

impl Res {
    #[allow(clippy::too_many_arguments)]
    fn forward(
        &self,
        p: &[f32],
        x: &[f32],
        b: usize,
        t: usize,
        film: &[f32],
        fw: usize,
        c: &mut ResCache,
        ws: &mut Workspace,
    ) {
        c.x.clear();
        c.x.extend_from_slice(x);
        self.b1.forward(p, &c.x, b, t, &mut c.b1, ws);
        let co = self.cout();
        c.f.clear();
        c.f.resize(b * t * co, 0.0);
        for bi in 0..b {
            let row = &film[bi * fw + self.film..bi * fw + self.film + 2 * co];
            let (scale, shift) = row.split_at(co);
            for ti in 0..t {
                let at = (bi * t + ti) * co;
                for ch in 0..co {
                    c.f[at + ch] = scale[ch] * c.b1.out[at + ch] + shift[ch];
                }
            }
        }
        self.b2.forward(p, &c.f, b, t, &mut c.b2, ws);
        match self.res {
            Some(r) => {
                let (w, bias) = r.weights(p);
                conv_forward(&r.s, &c.x, b, t, w, bias, &mut c.rcol, &mut c.out, ws);
                for (o, &v) in c.out.iter_mut().zip(&c.b2.out) {
                    *o += v;
                }
            }
            None => {
                c.out.clear();
                c.out
                    .extend(c.x.iter().zip(&c.b2.out).map(|(&a, &v)| a + v));
            }
        }
    }

    /// dout → parameter gradients into `g`, FiLM-output gradients into `dfilm`, the input
    /// gradient written to `dx`.
    #[allow(clippy::too_many_arguments)]
    fn backward(
        &self,
        p: &[f32],
        g: &mut [f32],
        c: &ResCache,
        b: usize,
        t: usize,
        film: &[f32],
        fw: usize,
        dout: &[f32],
        dfilm: &mut [f32],
        dx: &mut Vec<f32>,
        s: &mut Scratch,
        ws: &mut Workspace,
    ) {
        let (ci, co) = (self.cin(), self.cout());
        match self.res {
            Some(r) => {
                zeros(dx, b * t * ci);
                let (w, _) = r.weights(p);
                let (dw, db) = r.grads(g);
                conv_backward(
                    &r.s,
                    &c.x,
                    &c.rcol,
                    b,
                    t,
                    w,
                    dout,
                    dw,
                    db,
                    Some(dx),
                    &mut s.dcol,
                    ws,
                );
            }
            None => {
                dx.clear();
                dx.extend_from_slice(dout);
            }
        }
        zeros(&mut s.df, b * t * co);
        let mut df = std::mem::take(&mut s.df);
        self.b2
            .backward(p, g, &c.f, &c.b2, b, t, dout, Some(&mut df), s, ws);
        let mut da = std::mem::take(&mut s.da);
        da.clear();
        da.resize(b * t * co, 0.0);
        for bi in 0..b {
            let base = bi * fw + self.film;
            for ti in 0..t {
                let at = (bi * t + ti) * co;
                for ch in 0..co {
                    let d = df[at + ch];
                    dfilm[base + ch] += d * c.b1.out[at + ch];
                    dfilm[base + co + ch] += d;
                    da[at + ch] = d * film[base + ch];
                }
            }
        }
        self.b1
            .backward(p, g, &c.x, &c.b1, b, t, &da, Some(dx), s, ws);
        s.df = df;
        s.da = da;
    }
}

impl Unet {
    /// A network of `shape` with PyTorch's default initialisation drawn from `rng`.
    pub fn new(shape: &UnetShape, rng: &mut ChaCha8Rng) -> Self {
        let (layout, params) = Self::build(shape, Some(rng));
        Unet {
            shape: shape.clone(),
            params,
            layout,
        }
    }

    /// The number of parameters a network of `shape` has, without allocating it.
    pub fn param_count(shape: &UnetShape) -> usize {
        let mut a = Alloc {
            params: Vec::new(),
            len: 0,
            rng: None,
        };
        Self::layout(shape, &mut a);
        a.len
    }

    fn build(shape: &UnetShape, rng: Option<&mut ChaCha8Rng>) -> (Layout, Vec<f32>) {
        let mut a = Alloc {
            params: Vec::new(),
            len: 0,
            rng,
        };
        let layout = Self::layout(shape, &mut a);
        (layout, a.params)
    }

    fn layout(shape: &UnetShape, a: &mut Alloc) -> Layout {
        let (k, gr, d) = (shape.kernel, shape.groups, shape.step_embed);
        let step1 = a.lin(d, 4 * d);
        let step2 = a.lin(4 * d, d);
        let mut film_cols = 0;
        let mut res = |a: &mut Alloc, cin: usize, cout: usize| {
            let r = Res {
                b1: a.block(cin, cout, k, gr),
                b2: a.block(cout, cout, k, gr),
                film: film_cols,
                res: (cin != cout).then(|| a.conv(ConvShape::same(cin, cout, 1))),
            };
            film_cols += 2 * cout;
            r
        };
        let dims = &shape.down_dims;
        let n = dims.len();
        let mut down = Vec::new();
        for i in 0..n {
            let cin = if i == 0 { shape.act_dim } else { dims[i - 1] };
            let r1 = res(a, cin, dims[i]);
            let r2 = res(a, dims[i], dims[i]);
            let resample = (i + 1 < n).then(|| {
                a.conv(ConvShape {
                    cin: dims[i],
                    cout: dims[i],
                    k: 3,
                    stride: 2,
                    pad: 1,
                })
            });
            down.push(Level { r1, r2, resample });
        }
        let mid = vec![
            res(a, dims[n - 1], dims[n - 1]),
            res(a, dims[n - 1], dims[n - 1]),
        ];
        let mut up = Vec::new();
        for j in 0..n - 1 {
            let (d_in, d_out) = (dims[n - 2 - j], dims[n - 1 - j]);
            let r1 = res(a, 2 * d_out, d_in);
            let r2 = res(a, d_in, d_in);
            let resample = Some(a.conv_t(ConvShape {
                cin: d_in,
                cout: d_in,
                k: 4,
                stride: 2,
                pad: 1,
            }));
            up.push(Level { r1, r2, resample });
        }
        let fin = a.block(dims[0], dims[0], k, gr);
        let out = a.conv(ConvShape::same(dims[0], shape.act_dim, 1));
        let film = a.lin(d + shape.cond_dim, film_cols);
        Layout {
            step1,
            step2,
            film,
            down,
            mid,
            up,
            fin,
            out,
        }
    }

    /// The network of `shape` holding `params` (from a checkpoint); None if the count differs.
    pub fn with_params(shape: &UnetShape, params: Vec<f32>) -> Option<Self> {
        // Counted before anything is allocated: a damaged shape may ask for more than fits.
        if Self::param_count(shape) != params.len() {
            return None;
        }
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
        let mut net = Unet::new(shape, &mut rng);
        (net.params.len() == params.len()).then(|| {
            net.params = params;
            net
        })
    }

    /// Predicts the noise in `x` (b × horizon × act_dim) at diffusion steps `k` (one per sample)
    /// under the conditions `cond` (b × cond_dim); the prediction is `cache.output()`.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        x: &[f32],
        k: &[f32],
        cond: &[f32],
        b: usize,
        horizon: usize,
        cache: &mut UnetCache,
        ws: &mut Workspace,
    ) {
        let (p, l, sh) = (&self.params, &self.layout, &self.shape);
        let d = sh.step_embed;
        cache.b = b;
        zeros(&mut cache.emb0, b * d);
        for (i, row) in cache.emb0.chunks_exact_mut(d).enumerate() {
            step_embedding(k[i], d, row);
        }
        linear(p, &l.step1, &cache.emb0, b, &mut cache.l1, ws);
        cache.m1.clear();
        cache.m1.extend(cache.l1.iter().map(|&v| mish(v)));
        let mut e = Vec::new();
        linear(p, &l.step2, &cache.m1, b, &mut e, ws);
        let cw = d + sh.cond_dim;
        cache.gf.clear();
        for bi in 0..b {
            cache.gf.extend_from_slice(&e[bi * d..(bi + 1) * d]);
            cache
                .gf
                .extend_from_slice(&cond[bi * sh.cond_dim..(bi + 1) * sh.cond_dim]);
        }
        cache.mg.clear();
        cache.mg.extend(cache.gf.iter().map(|&v| mish(v)));
        linear(p, &l.film, &cache.mg, b, &mut cache.film, ws);
        debug_assert_eq!(cache.gf.len(), b * cw);
        let fw = l.film.o;
        let film = std::mem::take(&mut cache.film);

        cache.down.resize_with(l.down.len(), Default::default);
        cache.up.resize_with(l.up.len(), Default::default);
        cache.mid.resize_with(l.mid.len(), Default::default);
        let mut cur = x[..b * horizon * sh.act_dim].to_vec();
        let mut t = horizon;
        for (lvl, c) in l.down.iter().zip(cache.down.iter_mut()) {
            lvl.r1.forward(p, &cur, b, t, &film, fw, &mut c.0, ws);
            lvl.r2.forward(p, &c.0.out, b, t, &film, fw, &mut c.1, ws);
            match lvl.resample {
                Some(conv) => {
                    let (w, bias) = conv.weights(p);
                    conv_forward(&conv.s, &c.1.out, b, t, w, bias, &mut c.2, &mut cur, ws);
                    t = conv.s.t_out(t);
                }
                None => {
                    cur.clear();
                    cur.extend_from_slice(&c.1.out);
                }
            }
        }
        for (r, c) in l.mid.iter().zip(cache.mid.iter_mut()) {
            r.forward(p, &cur, b, t, &film, fw, c, ws);
            cur.clear();
            cur.extend_from_slice(&c.out);
        }
        let n = l.down.len();
        for (j, (lvl, c)) in l.up.iter().zip(cache.up.iter_mut()).enumerate() {
            let skip = &cache.down[n - 1 - j].1.out;
            let (cx, cs) = (cur.len() / (b * t), skip.len() / (b * t));
            let mut cat = Vec::with_capacity(b * t * (cx + cs));
            for i in 0..b * t {
                cat.extend_from_slice(&cur[i * cx..(i + 1) * cx]);
                cat.extend_from_slice(&skip[i * cs..(i + 1) * cs]);
            }
            lvl.r1.forward(p, &cat, b, t, &film, fw, &mut c.0, ws);
            lvl.r2.forward(p, &c.0.out, b, t, &film, fw, &mut c.1, ws);
            let conv = lvl.resample.expect("invariant: every up level upsamples");
            let (w, bias) = conv.weights(p);
            conv_t_forward(&conv.s, &c.1.out, b, t, w, bias, &mut c.2, &mut cur, ws);
            t = conv.s.t_out_transposed(t);
        }
        debug_assert_eq!(t, horizon);
        cache.fin_in = cur;
        l.fin.forward(p, &cache.fin_in, b, t, &mut cache.fin, ws);
        let (w, bias) = l.out.weights(p);
        let mut none = Vec::new();
        conv_forward(
            &l.out.s,
            &cache.fin.out,
            b,
            t,
            w,
            bias,
            &mut none,
            &mut cache.out,
            ws,
        );
        cache.film = film;
    }

    /// Backward of the last [`Unet::forward`] from `dy` (the gradient of the loss with respect
    /// to the output), adding the parameter gradients into `grads`.
    pub fn backward(
        &self,
        cache: &mut UnetCache,
        dy: &[f32],
        grads: &mut [f32],
        ws: &mut Workspace,
    ) {
        let (p, l, sh) = (&self.params, &self.layout, &self.shape);
        let b = cache.b;
        let g = grads;
        let mut s = std::mem::take(&mut cache.scratch);
        let fw = l.film.o;
        let film = &cache.film;
        zeros(&mut s.dfilm, b * fw);
        let mut dfilm = std::mem::take(&mut s.dfilm);
        let t_top = cache.fin.out.len() / (b * sh.down_dims[0]);
        let mut t = t_top;
        // Output convolution and the final block.
        let mut dcur = std::mem::take(&mut s.a);
        zeros(&mut dcur, b * t * sh.down_dims[0]);
        {
            let (w, _) = l.out.weights(p);
            let (dw, db) = l.out.grads(g);
            conv_backward(
                &l.out.s,
                &cache.fin.out,
                &[],
                b,
                t,
                w,
                dy,
                dw,
                db,
                Some(&mut dcur),
                &mut s.dcol,
                ws,
            );
        }
        let mut dnext = std::mem::take(&mut s.b);
        zeros(&mut dnext, cache.fin_in.len());
        l.fin.backward(
            p,
            g,
            &cache.fin_in,
            &cache.fin,
            b,
            t,
            &dcur,
            Some(&mut dnext),
            &mut s,
            ws,
        );
        std::mem::swap(&mut dcur, &mut dnext);
        // Up path, last level first.
        let n = l.down.len();
        s.skips.resize_with(n, Vec::new);
        for sk in s.skips.iter_mut() {
            sk.clear();
        }
        let mut tmp = std::mem::take(&mut s.c);
        for j in (0..l.up.len()).rev() {
            let (lvl, c) = (&l.up[j], &cache.up[j]);
            let conv = lvl.resample.expect("invariant: every up level upsamples");
            let t_in = t / 2;
            zeros(&mut dnext, c.1.out.len());
            {
                let (w, _) = conv.weights(p);
                let (dw, db) = conv.grads(g);
                conv_t_backward(
                    &conv.s,
                    &c.1.out,
                    b,
                    t_in,
                    w,
                    &dcur,
                    dw,
                    db,
                    &mut dnext,
                    &mut s.dcol,
                    ws,
                );
            }
            t = t_in;
            lvl.r2.backward(
                p, g, &c.1, b, t, film, fw, &dnext, &mut dfilm, &mut tmp, &mut s, ws,
            );
            lvl.r1.backward(
                p, g, &c.0, b, t, film, fw, &tmp, &mut dfilm, &mut dnext, &mut s, ws,
            );
            // Split the concatenation's gradient: current features first, then the skip.
            let cs = cache.down[n - 1 - j].1.out.len() / (b * t);
            let cx = lvl.r1.cin() - cs;
            dcur.clear();
            let skip = &mut s.skips[n - 1 - j];
            skip.clear();
            for i in 0..b * t {
                let row = &dnext[i * (cx + cs)..(i + 1) * (cx + cs)];
                dcur.extend_from_slice(&row[..cx]);
                skip.extend_from_slice(&row[cx..]);
            }
        }
        for (r, c) in l.mid.iter().zip(&cache.mid).rev() {
            r.backward(
                p, g, c, b, t, film, fw, &dcur, &mut dfilm, &mut dnext, &mut s, ws,
            );
            std::mem::swap(&mut dcur, &mut dnext);
        }
        for i in (0..n).rev() {
            let (lvl, c) = (&l.down[i], &cache.down[i]);
            // dcur is the gradient of this level's output (after the resample, if any).
            if let Some(conv) = lvl.resample {
                let t_in = t * 2;
                zeros(&mut dnext, c.1.out.len());
                let (w, _) = conv.weights(p);
                let (dw, db) = conv.grads(g);
                conv_backward(
                    &conv.s,
                    &c.1.out,
                    &c.2,
                    b,
                    t_in,
                    w,
                    &dcur,
                    dw,
                    db,
                    Some(&mut dnext),
                    &mut s.dcol,
                    ws,
                );
                std::mem::swap(&mut dcur, &mut dnext);
                t = t_in;
            }
            if !s.skips[i].is_empty() {
                for (d, &v) in dcur.iter_mut().zip(&s.skips[i]) {
                    *d += v;
                }
            }
            lvl.r2.backward(
                p, g, &c.1, b, t, film, fw, &dcur, &mut dfilm, &mut tmp, &mut s, ws,
            );
            lvl.r1.backward(
                p, g, &c.0, b, t, film, fw, &tmp, &mut dfilm, &mut dcur, &mut s, ws,
            );
        }
        // FiLM layer, then the step embedding's MLP (the observation condition needs no gradient).
        let dmg = &mut tmp;
        lin_backward(p, g, &l.film, &cache.mg, b, &dfilm, Some(dmg), ws);
        let d = sh.step_embed;
        let cw = d + sh.cond_dim;
        let mut de = Vec::with_capacity(b * d);
        for bi in 0..b {
            for j in 0..d {
                de.push(dmg[bi * cw + j] * mish_grad(cache.gf[bi * cw + j]));
            }
        }
        let mut dm1 = std::mem::take(&mut dnext);
        lin_backward(p, g, &l.step2, &cache.m1, b, &de, Some(&mut dm1), ws);
        mish_backward(&cache.l1, &mut dm1);
        lin_backward(p, g, &l.step1, &cache.emb0, b, &dm1, None, ws);
        s.a = dcur;
        s.b = dm1;
        s.c = tmp;
        s.dfilm = dfilm;
        cache.scratch = s;
    }

    /// Multiply-adds of one forward pass per sample over `horizon` steps (for throughput
    /// figures).
    pub fn macs_per_sample(&self, horizon: usize) -> u64 {
        let l = &self.layout;
        let res = |r: &Res, t: usize| {
            (r.b1.conv.s.weights() + r.b2.conv.s.weights() + r.res.map_or(0, |c| c.s.weights()))
                as u64
                * t as u64
        };
        let mut t = horizon;
        let mut m = (l.step1.i * l.step1.o + l.step2.i * l.step2.o + l.film.i * l.film.o) as u64;
        for lvl in &l.down {
            m += res(&lvl.r1, t) + res(&lvl.r2, t);
            if let Some(c) = lvl.resample {
                t = c.s.t_out(t);
                m += c.s.weights() as u64 * t as u64;
            }
        }
        m += l.mid.iter().map(|r| res(r, t)).sum::<u64>();
        for lvl in &l.up {
            m += res(&lvl.r1, t) + res(&lvl.r2, t);
            if let Some(c) = lvl.resample {
                m += c.s.weights() as u64 * t as u64;
                t = c.s.t_out_transposed(t);
            }
        }
        m + (l.fin.conv.s.weights() + l.out.s.weights()) as u64 * t as u64
    }
}

/// y (b × o) = x·W + bias.
fn linear(p: &[f32], l: &Lin, x: &[f32], b: usize, y: &mut Vec<f32>, ws: &mut Workspace) {
    zeros(y, b * l.o);
    gemm(
        b,
        l.o,
        l.i,
        MatRef::rows(x, l.i),
        MatRef::rows(&p[l.w..l.b()], l.o),
        y,
        false,
        Epilogue::Bias(&p[l.b()..l.b() + l.o]),
        ws,
    );
}

/// Backward of [`linear`]: adds dW, db into `g`; writes dx if asked.
#[allow(clippy::too_many_arguments)]
fn lin_backward(
    p: &[f32],
    g: &mut [f32],
    l: &Lin,
    x: &[f32],
    b: usize,
    dy: &[f32],
    dx: Option<&mut Vec<f32>>,
    ws: &mut Workspace,
) {
    let (dw, db) = g[l.w..l.b() + l.o].split_at_mut(l.i * l.o);
    gemm(
        l.i,
        l.o,
        b,
        MatRef::t(x, l.i),
        MatRef::rows(dy, l.o),
        dw,
        true,
        Epilogue::None,
        ws,
    );
    column_sums(dy, l.o, db);
    if let Some(dx) = dx {
        zeros(dx, b * l.i);
        gemm(
            b,
            l.i,
            l.o,
            MatRef::rows(dy, l.o),
            MatRef::t(&p[l.w..l.b()], l.o),
            dx,
            false,
            Epilogue::None,
            ws,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn tiny() -> UnetShape {
        UnetShape {
            act_dim: 2,
            cond_dim: 3,
            step_embed: 8,
            down_dims: vec![4, 8, 8],
            kernel: 3,
            groups: 2,
        }
    }

    #[test]
    fn shapes_are_checked() {
        assert!(tiny().check(8).is_ok());
        assert!(tiny().check(6).unwrap_err().contains("divisible by 2^2"));
        let mut s = tiny();
        s.down_dims = vec![4, 5];
        assert!(s.check(8).unwrap_err().contains("multiple of groups"));
        s = tiny();
        s.kernel = 4;
        assert!(s.check(8).is_err());
    }

    #[test]
    fn parameter_count_matches_pytorchs_for_the_papers_network() {
        // Chi et al.'s ConditionalUnet1D(input_dim=2, global_cond_dim=2·4, step embed 256,
        // down_dims (256, 512, 1024), kernel 5, n_groups 8, cond_predict_scale): PyTorch's
        // sum(p.numel()) counted layer by layer by hand from its constructor.
        let shape = UnetShape {
            act_dim: 2,
            cond_dim: 8,
            step_embed: 256,
            down_dims: vec![256, 512, 1024],
            kernel: 5,
            groups: 8,
        };
        let conv = |i: usize, o: usize, k: usize| i * o * k + o;
        let block = |i: usize, o: usize| conv(i, o, 5) + 2 * o;
        let cw = 256 + 8;
        let res = |i: usize, o: usize| {
            block(i, o)
                + block(o, o)
                + (cw * 2 * o + 2 * o)
                + if i != o { conv(i, o, 1) } else { 0 }
        };
        let step = (256 * 1024 + 1024) + (1024 * 256 + 256);
        let down = res(2, 256)
            + res(256, 256)
            + conv(256, 256, 3)
            + res(256, 512)
            + res(512, 512)
            + conv(512, 512, 3)
            + res(512, 1024)
            + res(1024, 1024);
        let mid = 2 * res(1024, 1024);
        let up = res(2048, 512)
            + res(512, 512)
            + conv(512, 512, 4)
            + res(1024, 256)
            + res(256, 256)
            + conv(256, 256, 4);
        let fin = block(256, 256) + conv(256, 2, 1);
        let want = step + down + mid + up + fin;
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let net = Unet::new(&shape, &mut rng);
        assert_eq!(net.params.len(), want);
        assert_eq!(Unet::param_count(&shape), want);
        assert!(want > 60_000_000, "{want}");
    }

    #[test]
    fn gradients_match_finite_differences() {
        let shape = tiny();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut net = Unet::new(&shape, &mut rng);
        // Random norm parameters, so their gradients are tested away from 1 and 0.
        for v in net.params.iter_mut() {
            *v += rng.random_range(-0.3f32..0.3);
        }
        let (b, h) = (2, 8);
        let x: Vec<f32> = (0..b * h * 2)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let cond: Vec<f32> = (0..b * 3).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let k = [3.0, 57.0];
        let r: Vec<f32> = (0..b * h * 2)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let mut ws = Workspace::default();
        let mut cache = UnetCache::default();
        let loss = |net: &Unet| -> f64 {
            let mut c = UnetCache::default();
            net.forward(&x, &k, &cond, b, h, &mut c, &mut Workspace::default());
            c.output().iter().zip(&r).map(|(a, b)| (a * b) as f64).sum()
        };
        net.forward(&x, &k, &cond, b, h, &mut cache, &mut ws);
        let mut g = vec![0.0; net.params.len()];
        net.backward(&mut cache, &r, &mut g, &mut ws);
        // Every parameter would take minutes; a spread of indices covers every layer kind.
        let n = net.params.len();
        let mut checked = 0;
        let mut worst = 0.0f64;
        for i in (0..n).step_by(7).chain([0, n - 1]) {
            let fd_at = |h: f32| {
                let mut plus = net.clone();
                plus.params[i] += h;
                let mut minus = net.clone();
                minus.params[i] -= h;
                (loss(&plus) - loss(&minus)) / (2.0 * h as f64)
            };
            // Richardson's extrapolation of two central differences (error O(h⁴)): the group
            // norms over a few values are curved enough that one difference at 1e-2 is off by 2%.
            let fd = (4.0 * fd_at(5e-3) - fd_at(1e-2)) / 3.0;
            let err = (fd - g[i] as f64).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            assert!(
                err < 5e-3,
                "parameter {i} of {n}: finite difference {fd} vs {}",
                g[i]
            );
            checked += 1;
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn a_bf16_forward_pass_stays_close_to_f32() {
        let shape = UnetShape {
            act_dim: 2,
            cond_dim: 4,
            step_embed: 32,
            down_dims: vec![32, 64, 64],
            kernel: 5,
            groups: 8,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let net = Unet::new(&shape, &mut rng);
        let (b, h) = (64, 8);
        let x: Vec<f32> = (0..b * h * 2)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect();
        let cond: Vec<f32> = (0..b * 4).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let k: Vec<f32> = (0..b).map(|i| (i % 100) as f32).collect();
        use crate::learn::bf16::Precision;
        let run = |p: Precision| {
            let mut c = UnetCache::default();
            net.forward(&x, &k, &cond, b, h, &mut c, &mut Workspace::new(p));
            c.output().to_vec()
        };
        let (f, bf) = (run(Precision::F32), run(Precision::Bf16));
        let scale = f.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
        let err = f
            .iter()
            .zip(&bf)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            err < 0.05 * scale,
            "max error {err} against max |y| {scale}"
        );
    }
}
