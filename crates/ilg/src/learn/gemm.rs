//! Single-precision matrix multiply for the small MLPs of SAC/RCE: C = [C +] op(A)·op(B), with an
//! optional fused bias / bias+ReLU epilogue. Packed panels and an 8×32 AVX-512 micro-kernel (an
//! AVX2+FMA one for CPUs without AVX-512, a portable fallback for the rest); skinny outputs (n < 8) take a dot-product path. Single-threaded and
//! deterministic: the summation order depends only on the shapes. A bf16 workspace sends large
//! products to `bf16.rs` (AMX tiles or emulated).

use super::bf16::{Bf16Scratch, Precision, gemm_bf16, takes_bf16};

/// A read-only matrix view: element (i, j) is `data[i * rs + j * cs]`.
#[derive(Clone, Copy)]
pub struct MatRef<'a> {
    /// The elements.
    pub data: &'a [f32],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

impl<'a> MatRef<'a> {
    /// A row-major `rows × cols` matrix.
    pub fn rows(data: &'a [f32], cols: usize) -> Self {
        MatRef {
            data,
            rs: cols,
            cs: 1,
        }
    }
    /// The transpose of a row-major matrix with `cols` columns.
    pub fn t(data: &'a [f32], cols: usize) -> Self {
        MatRef {
            data,
            rs: 1,
            cs: cols,
        }
    }
    #[inline(always)]
    fn at(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.rs + j * self.cs]
    }
}

/// What to do to each output element after the product.
#[derive(Clone, Copy)]
pub enum Epilogue<'a> {
    /// Nothing.
    None,
    /// Add `bias[j]` to column j.
    Bias(&'a [f32]),
    /// Add `bias[j]`, then max(·, 0).
    BiasRelu(&'a [f32]),
    /// Zero element (i, j) where `mask[i·n + j]` ≤ 0 (ReLU backward, fused).
    MaskBy(&'a [f32]),
}

impl Epilogue<'_> {
    /// The epilogue of element (i, j) of an m×n product whose sum is `v`.
    #[inline(always)]
    fn apply(&self, v: f32, i: usize, j: usize, n: usize) -> f32 {
        match *self {
            Epilogue::None => v,
            Epilogue::Bias(bias) => v + bias[j],
            Epilogue::BiasRelu(bias) => (v + bias[j]).max(0.0),
            Epilogue::MaskBy(mask) => {
                if mask[i * n + j] > 0.0 {
                    v
                } else {
                    0.0
                }
            }
        }
    }
}

const MR: usize = 8;
const NR: usize = 32;
/// K block: a packed B panel of KC × NR floats is 32 KB.
const KC: usize = 256;

/// Scratch space for packed panels, reused across calls (no allocation in the hot loop), and
/// the precision of the products run with it.
#[derive(Default, Debug, Clone)]
pub struct Workspace {
    a: Vec<f32>,
    b: Vec<f32>,
    precision: Precision,
    bf16: Bf16Scratch,
}

impl Workspace {
    /// A workspace whose products use `precision` (`Default` is f32).
    pub fn new(precision: Precision) -> Self {
        Workspace {
            precision,
            ..Workspace::default()
        }
    }

    /// The precision of the products.
    pub fn precision(&self) -> Precision {
        self.precision
    }
}

/// C (row-major m×n) = (accumulate ? C : 0) + A·B, then the epilogue; A is m×k, B is k×n. In
/// a bf16 workspace, products of at least 16 × 16 × 32 take the bf16 path (`bf16.rs`).
#[allow(clippy::too_many_arguments)]
pub fn gemm(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    ws: &mut Workspace,
) {
    if ws.precision == Precision::Bf16 && takes_bf16(m, n, k) {
        let mut s = std::mem::take(&mut ws.bf16);
        gemm_bf16(m, n, k, a, b, c, accumulate, epi, &mut s, |ra, rb, c| {
            gemm_f32(m, n, k, ra, rb, c, accumulate, epi, ws)
        });
        ws.bf16 = s;
        return;
    }
    gemm_f32(m, n, k, a, b, c, accumulate, epi, ws)
}

/// The f32 product.
#[allow(clippy::too_many_arguments)]
fn gemm_f32(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    ws: &mut Workspace,
) {
    #[cfg(target_arch = "x86_64")]
    if has_avx512() {
        // SAFETY: the CPU supports AVX-512F (checked at run time).
        return unsafe { gemm_avx512(m, n, k, a, b, c, accumulate, epi, ws) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked at run time).
        return unsafe { gemm_avx2(m, n, k, a, b, c, accumulate, epi, ws) };
    }
    gemm_impl::<GENERIC>(m, n, k, a, b, c, accumulate, epi, ws)
}

/// Which micro-kernel a compiled copy of the product uses.
const GENERIC: u8 = 0;
const AVX2: u8 = 1;
const AVX512: u8 = 2;

/// The whole product compiled for AVX2 + FMA (CPUs without AVX-512, e.g. AMD Zen 1–3): 8-wide
/// packing and thin paths, and the 4×16 FMA micro-kernel.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_avx2(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    ws: &mut Workspace,
) {
    gemm_impl::<AVX2>(m, n, k, a, b, c, accumulate, epi, ws)
}

/// The whole product compiled for AVX-512, so that the packing, the thin paths and the
/// epilogue vectorise 16 wide too.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_avx512(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    ws: &mut Workspace,
) {
    gemm_impl::<AVX512>(m, n, k, a, b, c, accumulate, epi, ws)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gemm_impl<const ISA: u8>(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    ws: &mut Workspace,
) {
    debug_assert!(c.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    // Long products in K blocks, so that a packed B panel (KC × NR floats) stays in L1; the
    // epilogue applies once, after the last block. A loop, not a recursion: a recursive
    // `gemm_impl` is not inlined into the `target_feature` wrappers, and its outlined copy
    // (packing, stores, thin paths) would be compiled for the baseline ISA only. Blocked
    // whatever m is, so that a row's sums do not depend on how many rows come with it.
    if k > KC && n >= 8 {
        let mut kb = 0;
        while kb < k {
            let kc = KC.min(k - kb);
            let last = kb + kc == k;
            let sa = MatRef {
                data: &a.data[kb * a.cs..],
                rs: a.rs,
                cs: a.cs,
            };
            let sb = MatRef {
                data: &b.data[kb * b.rs..],
                rs: b.rs,
                cs: b.cs,
            };
            let epi_b = if last { epi } else { Epilogue::None };
            gemm_block::<ISA>(m, n, kc, sa, sb, c, accumulate || kb > 0, epi_b, ws);
            kb += kc;
        }
        return;
    }
    gemm_block::<ISA>(m, n, k, a, b, c, accumulate, epi, ws)
}

/// One product with k ≤ `KC` (or too thin to block): the thin paths, or packed panels and the
/// tile loop.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gemm_block<const ISA: u8>(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    ws: &mut Workspace,
) {
    if n < 8 || k == 0 {
        return skinny(m, n, k, a, b, c, accumulate, epi);
    }
    // One or two rows, or a single k step (the backward pass through a one-unit output layer,
    // an outer product): row by row, bit-identical to the tiled kernel.
    if (m <= 2 || k == 1) && b.cs == 1 {
        return short::<ISA>(m, n, k, a, b, c, accumulate, epi);
    }
    let (mp, np) = (m.div_ceil(MR), n.div_ceil(NR));
    // Full panels are read in place when their layout allows (A always: any strides; B when its
    // rows are contiguous); the rest is packed into zero-padded panels.
    // B is always packed: read in place, a panel of rows 1 KB apart thrashes a few L1 sets.
    let b_direct = false;
    if b_direct {
        if !n.is_multiple_of(NR) {
            grow(&mut ws.b, NR * k);
            pack_b_panel(k, n, np - 1, b, &mut ws.b);
        }
    } else {
        grow(&mut ws.b, np * NR * k);
        for q in 0..np {
            pack_b_panel(k, n, q, b, &mut ws.b[q * NR * k..(q + 1) * NR * k]);
        }
    }
    // A is read in place when its rows are contiguous; a transposed A (rows 1 KB apart per
    // k step) is packed, for the same L1 reason as B.
    let a_direct = a.cs == 1;
    if a_direct {
        if !m.is_multiple_of(MR) {
            grow(&mut ws.a, MR * k);
            pack_a_panel(m, k, mp - 1, a, &mut ws.a);
        }
    } else {
        grow(&mut ws.a, mp * MR * k);
        for p in 0..mp {
            pack_a_panel(m, k, p, a, &mut ws.a[p * MR * k..(p + 1) * MR * k]);
        }
    }
    let (wa, wb) = (&ws.a[..], &ws.b[..]);
    let panels = Panels {
        m,
        n,
        k,
        a,
        b,
        wa,
        wb,
        a_direct,
        b_direct,
        accumulate,
        epi,
    };
    // Row panels are shared out between threads; each output element is computed by one
    // thread in the same order whatever the thread count, so results do not depend on it.
    let threads = rayon::current_num_threads();
    if threads > 1 && mp >= 2 && m * n * k >= PARALLEL_MACS {
        let per = mp.div_ceil(threads);
        let rows = per * MR * n;
        use rayon::prelude::*;
        c[..m * n]
            .par_chunks_mut(rows)
            .enumerate()
            .for_each(|(t, block)| panels.run::<ISA>(t * per, (t * per + per).min(mp), block));
    } else {
        panels.run::<ISA>(0, mp, &mut c[..m * n]);
    }
}

/// Products smaller than this many multiply-adds stay on one thread.
const PARALLEL_MACS: usize = 1 << 20;

/// Everything the tile loop reads, shared by the threads.
#[derive(Clone, Copy)]
struct Panels<'a> {
    m: usize,
    n: usize,
    k: usize,
    a: MatRef<'a>,
    b: MatRef<'a>,
    wa: &'a [f32],
    wb: &'a [f32],
    a_direct: bool,
    b_direct: bool,
    accumulate: bool,
    epi: Epilogue<'a>,
}

impl Panels<'_> {
    /// Computes row panels p_lo..p_hi into `c`, which holds rows p_lo·MR.. of C.
    #[inline(always)]
    fn run<const ISA: u8>(&self, p_lo: usize, p_hi: usize, c: &mut [f32]) {
        let Panels {
            m,
            n,
            k,
            a,
            b,
            wa,
            wb,
            a_direct,
            b_direct,
            accumulate,
            epi,
        } = *self;
        let r0 = p_lo * MR;
        let np = n.div_ceil(NR);
        let mut tile = [0.0f32; MR * NR];
        for q in 0..np {
            let (bp, b_rs) = if b_direct && (q + 1) * NR <= n {
                (&b.data[q * NR..], b.rs)
            } else if b_direct {
                (wb, NR)
            } else {
                (&wb[q * NR * k..], NR)
            };
            for p in p_lo..p_hi {
                let (ap, a_rs, a_cs) = if a_direct && (p + 1) * MR <= m {
                    (&a.data[p * MR * a.rs..], a.rs, a.cs)
                } else if a_direct {
                    (wa, 1, MR)
                } else {
                    (&wa[p * MR * k..], 1, MR)
                };
                #[cfg(target_arch = "x86_64")]
                if ISA == AVX2 {
                    // SAFETY: ISA is AVX2 only inside gemm_avx2, reached after the CPU check;
                    // the panels cover k steps of MR rows and NR columns at these strides.
                    unsafe { kernel_avx2(k, ap, a_rs, a_cs, bp, b_rs, &mut tile) };
                    store(m, n, p, q, r0, &tile, c, accumulate, epi);
                } else if ISA == AVX512 {
                    let full = (p + 1) * MR <= m && (q + 1) * NR <= n;
                    let (i0, j0) = (p * MR, q * NR);
                    let direct = full.then(|| Direct {
                        c: c[(i0 - r0) * n + j0..].as_mut_ptr(),
                        ldc: n,
                        accumulate,
                        epi: match epi {
                            Epilogue::None => DirectEpi::None,
                            Epilogue::Bias(bias) => DirectEpi::Bias(bias[j0..].as_ptr()),
                            Epilogue::BiasRelu(bias) => DirectEpi::BiasRelu(bias[j0..].as_ptr()),
                            Epilogue::MaskBy(mask) => {
                                DirectEpi::MaskBy(mask[i0 * n + j0..].as_ptr())
                            }
                        },
                    });
                    // SAFETY: ISA is AVX512 only inside gemm_avx512, reached after the CPU
                    // check; the panels cover k steps of MR rows and NR columns at these
                    // strides, and a direct tile lies inside this block of C (and the mask).
                    unsafe { kernel_avx512(k, ap, a_rs, a_cs, bp, b_rs, &mut tile, direct) };
                    if !full {
                        store(m, n, p, q, r0, &tile, c, accumulate, epi);
                    }
                } else {
                    kernel_generic(k, ap, a_rs, a_cs, bp, b_rs, &mut tile);
                    store(m, n, p, q, r0, &tile, c, accumulate, epi);
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    kernel_generic(k, ap, a_rs, a_cs, bp, b_rs, &mut tile);
                    store(m, n, p, q, r0, &tile, c, accumulate, epi);
                }
            }
        }
    }
}

/// Grows a scratch buffer to at least `n` floats, never shrinking it: packing overwrites
/// every float it later reads, so there is nothing to clear.
fn grow(v: &mut Vec<f32>, n: usize) {
    if v.len() < n {
        v.resize(n, 0.0);
    }
}

/// The micro-kernel of f32 products on this CPU, for `ilg --version`.
pub fn f32_kernel() -> &'static str {
    if has_avx512() {
        "AVX-512 f32 (8×32 tiles)"
    } else if has_avx2_fma() {
        "AVX2+FMA f32 (8×32 tiles as 4×16 blocks)"
    } else {
        "portable f32"
    }
}

/// The f32 kernel this process uses, chosen once: the best the CPU has, or a lower one named
/// by `ILG_F32_PATH=portable|avx2` (to compare them; a path the CPU lacks falls back down).
fn f32_isa() -> u8 {
    static ISA: std::sync::OnceLock<u8> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let best = if std::is_x86_feature_detected!("avx512f") {
            AVX512
        } else if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            AVX2
        } else {
            GENERIC
        };
        #[cfg(not(target_arch = "x86_64"))]
        let best = GENERIC;
        match std::env::var("ILG_F32_PATH").as_deref() {
            Ok("portable") => GENERIC,
            Ok("avx2") => best.min(AVX2),
            _ => best,
        }
    })
}

fn has_avx2_fma() -> bool {
    f32_isa() == AVX2
}

fn has_avx512() -> bool {
    f32_isa() == AVX512
}

/// Packs rows p·MR.. of A (zero-padded past m) as panel[kk·MR + r].
#[inline(always)]
fn pack_a_panel(m: usize, k: usize, p: usize, a: MatRef, panel: &mut [f32]) {
    let i0 = p * MR;
    if a.rs == 1 && i0 + MR <= m {
        // Transposed A: the MR values of each k step are contiguous.
        for (kk, dst) in panel.chunks_exact_mut(MR).take(k).enumerate() {
            dst.copy_from_slice(&a.data[kk * a.cs + i0..kk * a.cs + i0 + MR]);
        }
        return;
    }
    for kk in 0..k {
        for r in 0..MR {
            let i = p * MR + r;
            panel[kk * MR + r] = if i < m { a.at(i, kk) } else { 0.0 };
        }
    }
}

/// Packs columns q·NR.. of B (zero-padded past n) as panel[kk·NR + c].
#[inline(always)]
fn pack_b_panel(k: usize, n: usize, q: usize, b: MatRef, panel: &mut [f32]) {
    let j0 = q * NR;
    let cols = NR.min(n - j0);
    if b.rs == 1 {
        // Transposed B: walk each column's contiguous run of k.
        for cc in 0..NR {
            if cc < cols {
                let col = &b.data[(j0 + cc) * b.cs..(j0 + cc) * b.cs + k];
                for (kk, &v) in col.iter().enumerate() {
                    panel[kk * NR + cc] = v;
                }
            } else {
                for kk in 0..k {
                    panel[kk * NR + cc] = 0.0;
                }
            }
        }
    } else if b.cs == 1 && cols == NR {
        for (kk, dst) in panel.chunks_exact_mut(NR).take(k).enumerate() {
            dst.copy_from_slice(&b.data[kk * b.rs + j0..kk * b.rs + j0 + NR]);
        }
    } else {
        for kk in 0..k {
            for cc in 0..NR {
                panel[kk * NR + cc] = if cc < cols { b.at(kk, j0 + cc) } else { 0.0 };
            }
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn store(
    m: usize,
    n: usize,
    p: usize,
    q: usize,
    r0: usize,
    tile: &[f32; MR * NR],
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
) {
    let (i0, j0) = (p * MR, q * NR);
    let (rows, cols) = (MR.min(m - i0), NR.min(n - j0));
    store_tile(tile, NR, i0, j0, rows, cols, n, r0, c, accumulate, epi);
}

/// Writes the `rows` × `cols` sums in `tile` (row stride `ld`), whose top-left element is
/// (i0, j0) of the output, into `c` (rows r0.. of the output, n columns): adds C if
/// `accumulate`, then the epilogue. Shared by the f32 and bf16 kernels' edge blocks.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn store_tile(
    tile: &[f32],
    ld: usize,
    i0: usize,
    j0: usize,
    rows: usize,
    cols: usize,
    n: usize,
    r0: usize,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
) {
    for r in 0..rows {
        let li = i0 - r0 + r;
        let dst = &mut c[li * n + j0..li * n + j0 + cols];
        let src = &tile[r * ld..r * ld + cols];
        match epi {
            Epilogue::None => {
                if accumulate {
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
                } else {
                    dst.copy_from_slice(src);
                }
            }
            Epilogue::MaskBy(mask) => {
                let mask = &mask[(i0 + r) * n + j0..(i0 + r) * n + j0 + cols];
                for ((d, s), mm) in dst.iter_mut().zip(src).zip(mask) {
                    let v = if accumulate { *d + s } else { *s };
                    *d = if *mm > 0.0 { v } else { 0.0 };
                }
            }
            Epilogue::Bias(bias) | Epilogue::BiasRelu(bias) => {
                let relu = matches!(epi, Epilogue::BiasRelu(_));
                let bias = &bias[j0..j0 + cols];
                for ((d, s), bb) in dst.iter_mut().zip(src).zip(bias) {
                    let v = if accumulate { *d + s + bb } else { s + bb };
                    *d = if relu { v.max(0.0) } else { v };
                }
            }
        }
    }
}

#[inline(always)]
fn kernel_generic(
    k: usize,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    tile: &mut [f32; MR * NR],
) {
    let mut acc = [[0.0f32; NR]; MR];
    for kk in 0..k {
        let brow = &b[kk * b_rs..kk * b_rs + NR];
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let av = a[r * a_rs + kk * a_cs];
            for (x, &bv) in acc_r.iter_mut().zip(brow) {
                *x += av * bv;
            }
        }
    }
    for r in 0..MR {
        tile[r * NR..(r + 1) * NR].copy_from_slice(&acc[r]);
    }
}

/// The 8×32 tile on AVX2 + FMA, as four 4×16 blocks: 8 ymm accumulators, two B loads and four
/// broadcasts of A per k step (16 ymm registers cannot hold a whole row pair of the tile).
/// Each element is one FMA chain over k in order, as in the AVX-512 kernel, so the two give
/// the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn kernel_avx2(
    k: usize,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    tile: &mut [f32; MR * NR],
) {
    use std::arch::x86_64::*;
    debug_assert!(k == 0 || a.len() > (MR - 1) * a_rs + (k - 1) * a_cs);
    debug_assert!(k == 0 || b.len() >= (k - 1) * b_rs + NR);
    for rh in 0..2 {
        let rows: [*const f32; 4] = std::array::from_fn(|r| a[(4 * rh + r) * a_rs..].as_ptr());
        for ch in 0..2 {
            let mut c = [_mm256_setzero_ps(); 8];
            let mut bp = b[16 * ch..].as_ptr();
            for kk in 0..k {
                let off = kk * a_cs;
                // SAFETY: the debug-asserted extents above bound every read.
                unsafe {
                    let b0 = _mm256_loadu_ps(bp);
                    let b1 = _mm256_loadu_ps(bp.add(8));
                    for r in 0..4 {
                        let av = _mm256_set1_ps(*rows[r].add(off));
                        c[2 * r] = _mm256_fmadd_ps(av, b0, c[2 * r]);
                        c[2 * r + 1] = _mm256_fmadd_ps(av, b1, c[2 * r + 1]);
                    }
                    bp = bp.add(b_rs);
                }
            }
            let t = tile.as_mut_ptr();
            for r in 0..4 {
                // SAFETY: the tile holds MR·NR floats; row 4·rh + r, columns 16·ch.. + 16.
                unsafe {
                    let dst = t.add((4 * rh + r) * NR + 16 * ch);
                    _mm256_storeu_ps(dst, c[2 * r]);
                    _mm256_storeu_ps(dst.add(8), c[2 * r + 1]);
                }
            }
        }
    }
}

/// The 8×32 tile: 16 zmm accumulators, two B loads and eight broadcasts of A per k step.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
unsafe fn kernel_avx512(
    k: usize,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    tile: &mut [f32; MR * NR],
    direct: Option<Direct>,
) {
    use std::arch::x86_64::*;
    debug_assert!(k == 0 || a.len() > (MR - 1) * a_rs + (k - 1) * a_cs);
    debug_assert!(k == 0 || b.len() >= (k - 1) * b_rs + NR);
    let mut c = [_mm512_setzero_ps(); 2 * MR];
    let rows: [*const f32; MR] = std::array::from_fn(|r| a[r * a_rs..].as_ptr());
    let mut bp = b.as_ptr();
    for kk in 0..k {
        let off = kk * a_cs;
        // SAFETY: the debug-asserted extents above bound every read.
        unsafe {
            let b0 = _mm512_loadu_ps(bp);
            let b1 = _mm512_loadu_ps(bp.add(16));
            for r in 0..MR {
                let av = _mm512_set1_ps(*rows[r].add(off));
                c[2 * r] = _mm512_fmadd_ps(av, b0, c[2 * r]);
                c[2 * r + 1] = _mm512_fmadd_ps(av, b1, c[2 * r + 1]);
            }
            bp = bp.add(b_rs);
        }
    }
    if let Some(d) = direct {
        // A full tile: accumulate, epilogue and store straight from the registers.
        for r in 0..MR {
            for h in 0..2 {
                // SAFETY: `Direct` points at a full MR×NR tile of C (and of the mask) with
                // row stride ldc, and at NR bias values.
                unsafe {
                    let dst = d.c.add(r * d.ldc + 16 * h);
                    let mut v = c[2 * r + h];
                    if d.accumulate {
                        v = _mm512_add_ps(v, _mm512_loadu_ps(dst));
                    }
                    match d.epi {
                        DirectEpi::None => {}
                        DirectEpi::Bias(bias) => {
                            v = _mm512_add_ps(v, _mm512_loadu_ps(bias.add(16 * h)))
                        }
                        DirectEpi::BiasRelu(bias) => {
                            v = _mm512_add_ps(v, _mm512_loadu_ps(bias.add(16 * h)));
                            v = _mm512_max_ps(v, _mm512_setzero_ps());
                        }
                        DirectEpi::MaskBy(mask) => {
                            let mv = _mm512_loadu_ps(mask.add(r * d.ldc + 16 * h));
                            let keep = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(mv, _mm512_setzero_ps());
                            v = _mm512_maskz_mov_ps(keep, v);
                        }
                    }
                    _mm512_storeu_ps(dst, v);
                }
            }
        }
        return;
    }
    let t = tile.as_mut_ptr();
    for r in 0..MR {
        // SAFETY: the tile holds MR·NR floats.
        unsafe {
            _mm512_storeu_ps(t.add(r * NR), c[2 * r]);
            _mm512_storeu_ps(t.add(r * NR + 16), c[2 * r + 1]);
        }
    }
}

/// Where a full tile goes when the kernel stores it itself.
#[derive(Clone, Copy)]
struct Direct {
    c: *mut f32,
    ldc: usize,
    accumulate: bool,
    epi: DirectEpi,
}

/// The epilogue as raw pointers, already offset to the tile.
#[derive(Clone, Copy)]
enum DirectEpi {
    None,
    Bias(*const f32),
    BiasRelu(*const f32),
    MaskBy(*const f32),
}

/// m ≤ 2 with row-major B (one-observation inference): each row of C in blocks of NR columns,
/// scaled rows of B summed with no packing. Every element is the tiled kernel's sum (one chain
/// from zero over k in order, fused multiply-adds on the x86 paths, plain ones on the portable
/// path, as `kernel_generic`), then the same store: so one observation's row is bit-identical
/// to its row in a batch (`ilg eval` batches rollouts that `ilg render` runs one by one).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn short<const ISA: u8>(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
) {
    #[inline(always)]
    fn step<const ISA: u8>(acc: &mut [f32], av: f32, brow: &[f32]) {
        if ISA == GENERIC {
            acc.iter_mut().zip(brow).for_each(|(x, &bv)| *x += av * bv);
        } else {
            acc.iter_mut()
                .zip(brow)
                .for_each(|(x, &bv)| *x = av.mul_add(bv, *x));
        }
    }
    for i in 0..m {
        for j0 in (0..n).step_by(NR) {
            let cols = NR.min(n - j0);
            let mut acc = [0.0f32; NR];
            if cols == NR && ISA != GENERIC {
                // A whole block: the sums in vector registers.
                #[cfg(target_arch = "x86_64")]
                // SAFETY: ISA is AVX2 or AVX-512 only when the CPU has it (`f32_isa`); the
                // block's k rows of NR columns lie inside B (row-major, cols == NR).
                unsafe {
                    row_block_x86::<ISA>(k, a, i, &b.data[j0..], b.rs, &mut acc)
                };
            } else {
                for kk in 0..k {
                    let brow = &b.data[kk * b.rs + j0..kk * b.rs + j0 + cols];
                    step::<ISA>(&mut acc[..cols], a.at(i, kk), brow);
                }
            }
            store_tile(&acc, NR, i, j0, 1, cols, n, 0, c, accumulate, epi);
        }
    }
}

/// One row's sums over k of NR columns of B (row stride `b_rs`, from `b[0]`), as fused
/// multiply-add chains from zero in k order: the micro-kernels' arithmetic.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn row_block_x86<const ISA: u8>(
    k: usize,
    a: MatRef,
    i: usize,
    b: &[f32],
    b_rs: usize,
    acc: &mut [f32; NR],
) {
    use std::arch::x86_64::*;
    // Checked in release builds too: the loads below read B through raw pointers.
    assert!(
        k == 0 || b.len() >= (k - 1) * b_rs + NR,
        "B too short for its k rows"
    );
    let bp = b.as_ptr();
    // SAFETY (all blocks below): the caller's ISA is available and B's extent is asserted.
    if ISA == AVX512 {
        unsafe {
            let (mut c0, mut c1) = (_mm512_setzero_ps(), _mm512_setzero_ps());
            for kk in 0..k {
                let av = _mm512_set1_ps(a.at(i, kk));
                let row = bp.add(kk * b_rs);
                c0 = _mm512_fmadd_ps(av, _mm512_loadu_ps(row), c0);
                c1 = _mm512_fmadd_ps(av, _mm512_loadu_ps(row.add(16)), c1);
            }
            _mm512_storeu_ps(acc.as_mut_ptr(), c0);
            _mm512_storeu_ps(acc.as_mut_ptr().add(16), c1);
        }
    } else {
        unsafe {
            let mut c = [_mm256_setzero_ps(); 4];
            for kk in 0..k {
                let av = _mm256_set1_ps(a.at(i, kk));
                let row = bp.add(kk * b_rs);
                for (q, cq) in c.iter_mut().enumerate() {
                    *cq = _mm256_fmadd_ps(av, _mm256_loadu_ps(row.add(8 * q)), *cq);
                }
            }
            for (q, cq) in c.iter().enumerate() {
                _mm256_storeu_ps(acc.as_mut_ptr().add(8 * q), *cq);
            }
        }
    }
}

/// n < 8: each output is a dot product over k (A rows are contiguous when A is row-major).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn skinny(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
) {
    if a.rs == 1 && m <= 4096 {
        // Transposed A (a weight gradient hᵀ·δ): accumulate contiguous rows of h, scaled by
        // δ, into one column of C at a time.
        let mut acc = [0.0f32; 4096];
        for j in 0..n {
            let acc = &mut acc[..m];
            acc.fill(0.0);
            for kk in 0..k {
                let bv = b.at(kk, j);
                let row = &a.data[kk * a.cs..kk * a.cs + m];
                acc.iter_mut().zip(row).for_each(|(x, &h)| *x += h * bv);
            }
            for (i, &s) in acc.iter().enumerate() {
                let d = &mut c[i * n + j];
                let v = if accumulate { *d + s } else { s };
                *d = epi.apply(v, i, j, n);
            }
        }
        return;
    }
    // Row-major A: B's n columns packed contiguously once, then every row of A (read once,
    // kept in L1) against all of them.
    let mut cols = [0.0f32; 8 * 1024];
    if a.cs == 1 && k <= 1024 {
        for j in 0..n {
            for kk in 0..k {
                cols[j * k + kk] = b.at(kk, j);
            }
        }
        for i in 0..m {
            let row = &a.data[i * a.rs..i * a.rs + k];
            for j in 0..n {
                let s = dot(row, &cols[j * k..(j + 1) * k]);
                let d = &mut c[i * n + j];
                let v = if accumulate { *d + s } else { s };
                *d = epi.apply(v, i, j, n);
            }
        }
        return;
    }
    for j in 0..n {
        for i in 0..m {
            let s: f32 = (0..k).map(|kk| a.at(i, kk) * b.at(kk, j)).sum();
            let d = &mut c[i * n + j];
            let v = if accumulate { *d + s } else { s };
            *d = epi.apply(v, i, j, n);
        }
    }
}

/// Dot product in 16 independent lanes (vectorises; fixed order, so deterministic).
#[inline(always)]
fn dot(x: &[f32], y: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let (xc, yc) = (x.chunks_exact(16), y.chunks_exact(16));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (a, b) in xc.zip(yc) {
        for l in 0..16 {
            acc[l] += a[l] * b[l];
        }
    }
    let mut s: f32 = acc.iter().sum();
    for (a, b) in xr.iter().zip(yr) {
        s += a * b;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear congruential stream of values in [-0.5, 0.5).
    fn uniform(mut seed: u32) -> impl FnMut() -> f32 {
        move || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        }
    }

    fn naive(m: usize, n: usize, k: usize, a: MatRef, b: MatRef) -> Vec<f64> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k)
                    .map(|kk| a.at(i, kk) as f64 * b.at(kk, j) as f64)
                    .sum();
            }
        }
        c
    }

    #[test]
    fn threads_share_the_work_without_changing_a_bit() {
        let (m, n, k) = (300, 256, 64);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
            .collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 104729) % 1000) as f32 / 1000.0 - 0.5)
            .collect();
        let bias = vec![0.1f32; n];
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut c = vec![0.0f32; m * n];
                let mut ws = Workspace::default();
                gemm(
                    m,
                    n,
                    k,
                    MatRef::rows(&a, k),
                    MatRef::rows(&b, n),
                    &mut c,
                    false,
                    Epilogue::BiasRelu(&bias),
                    &mut ws,
                );
                c
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
        let want = naive(m, n, k, MatRef::rows(&a, k), MatRef::rows(&b, n));
        for i in 0..m * n {
            assert!((one[i] as f64 - (want[i] + 0.1).max(0.0)).abs() < 1e-4);
        }
    }

    /// A row of C is the same bits whether it is computed alone, with a few rows or in a
    /// large batch (one observation's action equals its row of a batched evaluation), for
    /// every layout, both kinds of store and products longer than a K block.
    #[test]
    fn a_row_does_not_depend_on_the_rows_beside_it() {
        let mut rnd = uniform(7);
        let mut ws = Workspace::default();
        for &(m, n, k) in &[
            (37, 64, 55),
            (20, 14, 64),
            (19, 256, 256),
            (11, 40, 600),
            (9, 8, 1),
        ] {
            let a: Vec<f32> = (0..m * k).map(|_| rnd()).collect();
            let b: Vec<f32> = (0..k * n).map(|_| rnd()).collect();
            let bias: Vec<f32> = (0..n).map(|_| rnd()).collect();
            let c0: Vec<f32> = (0..m * n).map(|_| rnd()).collect();
            for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
                // Rows 0..rows of A in the layout asked for (a transposed A is k × rows).
                let a_of = |rows: usize| -> Vec<f32> {
                    if ta {
                        (0..k * rows)
                            .map(|x| a[(x % rows) * k + x / rows])
                            .collect()
                    } else {
                        a[..rows * k].to_vec()
                    }
                };
                let bm = if tb {
                    MatRef::t(&b, k)
                } else {
                    MatRef::rows(&b, n)
                };
                for (accumulate, epi) in [
                    (false, Epilogue::BiasRelu(&bias)),
                    (true, Epilogue::Bias(&bias)),
                    (false, Epilogue::None),
                ] {
                    let mut run = |rows: usize| {
                        let ar = a_of(rows);
                        let am = if ta {
                            MatRef::t(&ar, rows)
                        } else {
                            MatRef::rows(&ar, k)
                        };
                        let mut c = c0[..rows * n].to_vec();
                        gemm(rows, n, k, am, bm, &mut c, accumulate, epi, &mut ws);
                        c
                    };
                    let all = run(m);
                    for rows in [1, 2, 3, 8, 9] {
                        let some = run(rows);
                        for (x, (p, q)) in some.iter().zip(&all).enumerate() {
                            assert_eq!(
                                p.to_bits(),
                                q.to_bits(),
                                "{m}x{n}x{k} {ta} {tb} {accumulate}: {rows} rows, element {x}: \
                                 {p} alone vs {q} in the batch"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn matches_a_naive_product_for_every_layout_and_odd_shapes() {
        let mut rnd = uniform(1);
        let mut ws = Workspace::default();
        for &(m, n, k) in &[
            (1, 1, 1),
            (5, 3, 7),
            (3, 40, 17),
            (1, 256, 6),
            (8, 32, 16),
            (13, 37, 5),
            (33, 70, 129),
            (256, 256, 6),
            (9, 8, 300),
        ] {
            let a: Vec<f32> = (0..m * k).map(|_| rnd()).collect();
            let b: Vec<f32> = (0..k * n).map(|_| rnd()).collect();
            let bias: Vec<f32> = (0..n).map(|_| rnd()).collect();
            for (ta, tb) in [(false, false), (true, false), (false, true), (true, true)] {
                let am = if ta {
                    MatRef::t(&a, m)
                } else {
                    MatRef::rows(&a, k)
                };
                let bm = if tb {
                    MatRef::t(&b, k)
                } else {
                    MatRef::rows(&b, n)
                };
                let want = naive(m, n, k, am, bm);
                let mut c = vec![0.25f32; m * n];
                gemm(
                    m,
                    n,
                    k,
                    am,
                    bm,
                    &mut c,
                    true,
                    Epilogue::BiasRelu(&bias),
                    &mut ws,
                );
                for i in 0..m * n {
                    let w = (want[i] + 0.25 + bias[i % n] as f64).max(0.0);
                    assert!(
                        (c[i] as f64 - w).abs() < 1e-4,
                        "{m}x{n}x{k} {ta} {tb} at {i}: {} vs {w}",
                        c[i]
                    );
                }
                let mask: Vec<f32> = (0..m * n).map(|i| (i % 3) as f32 - 0.5).collect();
                gemm(
                    m,
                    n,
                    k,
                    am,
                    bm,
                    &mut c,
                    false,
                    Epilogue::MaskBy(&mask),
                    &mut ws,
                );
                for i in 0..m * n {
                    let w = if mask[i] > 0.0 { want[i] } else { 0.0 };
                    assert!(
                        (c[i] as f64 - w).abs() < 1e-4,
                        "mask {m}x{n}x{k} {ta} {tb} at {i}"
                    );
                }
            }
        }
    }
}
