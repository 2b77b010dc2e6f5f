//! Mixed-precision matrix multiply: C = [C +] op(A)·op(B) with A and B rounded to bfloat16
//! (round to nearest even) and every product summed in f32, then the f32 epilogue. On CPUs with
//! AMX (Sapphire Rapids and later) the product runs on the tile unit (`tdpbf16ps`, 16×16 f32
//! accumulators, 32 bf16 per row); elsewhere the rounded operands go through the f32 kernels of
//! `gemm.rs` (same rounding, the same exact bf16·bf16 products, another summation order).
//!
//! Layout of the packed operands (Intel SDM vol. 1 ch. 18, `TDPBF16PS`): an A tile is 16 rows
//! of 32 consecutive k values; a B tile is 16 rows of k pairs, each row holding for 16 columns
//! the pair (B[2r][j], B[2r+1][j]) ("VNNI" order). Packing converts f32 → bf16 with
//! AVX-512-BF16 and transposes 16×16 blocks of 32-bit pairs in registers where the source is
//! laid out the other way. Output blocks of 32×32 (2×2 tiles) are computed one at a time, k
//! summed in one tile chain, so each element's summation order depends only on the shapes:
//! results are identical across runs and thread counts.

use std::sync::OnceLock;

use serde::{Deserialize, Serialize};

use super::gemm::{Epilogue, MatRef, store_tile};

/// Which arithmetic the networks' matrix products use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// f32 inputs, f32 accumulation.
    #[default]
    F32,
    /// bf16 inputs (weights and activations rounded), f32 accumulation; master weights, Adam
    /// state, losses and all element-wise work stay f32.
    Bf16,
}

impl Precision {
    /// The name used in task files and run.json.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        }
    }
}

/// The path bf16 products take on this machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bf16Path {
    /// AMX tiles (`amx-bf16`), packing with AVX-512-BF16.
    Amx,
    /// AVX-512-BF16 dot products (`vdpbf16ps`) on the same packed tiles (CPUs without AMX, e.g.
    /// Zen 4).
    Avx512Bf16,
    /// Operands rounded to bf16, then the f32 kernels.
    Emulated,
}

/// Products with fewer rows or columns than this, or a shorter k, stay f32: a tile would be
/// mostly padding, and these (input and output layers) cost little.
pub const MIN_MN: usize = 16;
/// See [`MIN_MN`].
pub const MIN_K: usize = 32;

/// The best path this CPU offers, chosen once per process: AMX (CPUID, and Linux granting the
/// tile data with `arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)`), else AVX-512-BF16,
/// else emulation. `ILG_BF16_PATH=amx|avx512-bf16|emulated` asks for a path (to compare them);
/// one the CPU lacks falls back down that order.
pub fn bf16_path() -> Bf16Path {
    static PATH: OnceLock<Bf16Path> = OnceLock::new();
    *PATH.get_or_init(|| {
        let asked = std::env::var("ILG_BF16_PATH").unwrap_or_default();
        #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
        {
            if !matches!(asked.as_str(), "avx512-bf16" | "emulated") && amx::available() {
                return Bf16Path::Amx;
            }
            if asked != "emulated" && amx::has_avx512_bf16() {
                return Bf16Path::Avx512Bf16;
            }
        }
        let _ = asked;
        Bf16Path::Emulated
    })
}

/// One line saying which kernels the products of each precision use here.
pub fn kernel_report() -> String {
    let f32_path = super::gemm::f32_kernel();
    let bf16 = match bf16_path() {
        Bf16Path::Amx => "AMX tiles (tdpbf16ps, bf16 in, f32 accumulate)",
        Bf16Path::Avx512Bf16 => "AVX-512-BF16 (vdpbf16ps, bf16 in, f32 accumulate; no AMX here)",
        Bf16Path::Emulated => {
            "emulated (operands rounded to bf16, f32 kernels; no AMX or AVX-512-BF16 here)"
        }
    };
    format!("matrix products: f32 via {f32_path}; bf16 via {bf16}")
}

/// Rounds an f32 to the nearest bf16 (ties to even), as `VCVTNE2PS2BF16` does: NaN stays a
/// quiet NaN and denormal inputs become zero.
#[inline(always)]
pub fn to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) | 0x40) as u16;
    }
    if bits & 0x7f80_0000 == 0 {
        return ((bits >> 16) & 0x8000) as u16;
    }
    let round = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(round) >> 16) as u16
}

/// A bf16 widened back to f32 (exact).
#[inline(always)]
pub fn from_bf16(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

/// Scratch space of the bf16 path, reused across calls.
#[derive(Default, Debug, Clone)]
pub struct Bf16Scratch {
    a: Vec<u16>,
    b: Vec<u16>,
    /// Rounded copies of A and B for the emulated path.
    ra: Vec<f32>,
    rb: Vec<f32>,
}

/// True if a product of this shape takes the bf16 path (else it stays f32).
pub fn takes_bf16(m: usize, n: usize, k: usize) -> bool {
    m >= MIN_MN && n >= MIN_MN && k >= MIN_K
}

/// The bf16 product (see the module doc); `f32_gemm` runs the rounded operands on the f32
/// kernels where there is no AMX.
#[allow(clippy::too_many_arguments)]
pub(super) fn gemm_bf16(
    m: usize,
    n: usize,
    k: usize,
    a: MatRef,
    b: MatRef,
    c: &mut [f32],
    accumulate: bool,
    epi: Epilogue,
    s: &mut Bf16Scratch,
    f32_gemm: impl FnOnce(MatRef, MatRef, &mut [f32]),
) {
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    {
        let path = bf16_path();
        if path != Bf16Path::Emulated {
            // SAFETY: the AMX path is only chosen after CPUID reported amx-tile, amx-bf16 and
            // avx512-bf16 and the kernel granted the tile data permission; the AVX-512-BF16
            // path after CPUID reported avx512f, avx512bw and avx512-bf16.
            return unsafe { amx::gemm(m, n, k, a, b, c, accumulate, epi, s, path) };
        }
    }
    let _ = (accumulate, epi);
    round_into(&mut s.ra, m, k, a);
    round_into(&mut s.rb, k, n, b);
    f32_gemm(MatRef::rows(&s.ra, k), MatRef::rows(&s.rb, n), c);
}

/// `dst` = the rows × cols matrix `src`, row-major, each element rounded to bf16.
fn round_into(dst: &mut Vec<f32>, rows: usize, cols: usize, src: MatRef) {
    dst.clear();
    dst.extend(
        (0..rows * cols)
            .map(|e| from_bf16(to_bf16(src.data[(e / cols) * src.rs + (e % cols) * src.cs]))),
    );
}

/// Applies `accumulate` and the epilogue to a 32×32 block `t` of sums (row stride 32) whose
/// top-left element is (i0, j0) of the m×n output `c` (which holds rows row0..).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn store_block(
    t: &[f32; 1024],
    i0: usize,
    j0: usize,
    m: usize,
    n: usize,
    c: &mut [f32],
    row0: usize,
    accumulate: bool,
    epi: Epilogue,
) {
    let (rows, cols) = (32.min(m - i0), 32.min(n - j0));
    store_tile(t, 32, i0, j0, rows, cols, n, row0, c, accumulate, epi);
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod amx {
    //! The hardware paths: detection, packing (shared), the AMX 2×2-tile kernel and the
    //! AVX-512-BF16 (`vdpbf16ps`) kernel.
    use std::arch::asm;
    use std::arch::x86_64::*;

    use super::{Bf16Scratch, Epilogue, MatRef, store_block, to_bf16};

    /// `arch_prctl` codes (linux/arch/x86/include/uapi/asm/prctl.h) and the XSAVE feature
    /// number of the tile data.
    const SYS_ARCH_PRCTL: i64 = 158;
    const ARCH_REQ_XCOMP_PERM: i64 = 0x1023;
    const XFEATURE_XTILEDATA: i64 = 18;

    /// CPUID says avx512f, avx512bw and avx512-bf16 (enough for packing and `vdpbf16ps`).
    pub(super) fn has_avx512_bf16() -> bool {
        std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512bf16")
    }

    /// CPUID says amx-tile, amx-bf16 and avx512-bf16, and Linux grants the tile data.
    pub(super) fn available() -> bool {
        // CPUID leaf 7, subleaf 0: EDX bit 22 amx-bf16, bit 24 amx-tile.
        let leaf7 = __cpuid_count(7, 0);
        let amx_bf16 = leaf7.edx >> 22 & 1 == 1;
        let amx_tile = leaf7.edx >> 24 & 1 == 1;
        if !(amx_bf16 && amx_tile && has_avx512_bf16()) {
            return false;
        }
        let ret: i64;
        // SAFETY: arch_prctl(ARCH_REQ_XCOMP_PERM) only changes this process's permitted XSAVE
        // features; it reads no memory of ours.
        unsafe {
            asm!(
                "syscall",
                inlateout("rax") SYS_ARCH_PRCTL => ret,
                in("rdi") ARCH_REQ_XCOMP_PERM,
                in("rsi") XFEATURE_XTILEDATA,
                lateout("rcx") _,
                lateout("r11") _,
                options(nostack),
            );
        }
        ret == 0
    }

    /// Tiles of A: [m tiles (even count)][k blocks][16][32] bf16; tiles of B: [n tiles (even
    /// count)][k blocks][16][32]. 512 u16 = 1 KB per tile.
    const TILE: usize = 512;

    /// The product; see the module doc.
    ///
    /// # Safety
    /// Only after [`available`] returned true.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn gemm(
        m: usize,
        n: usize,
        k: usize,
        a: MatRef,
        b: MatRef,
        c: &mut [f32],
        accumulate: bool,
        epi: Epilogue,
        s: &mut Bf16Scratch,
        path: super::Bf16Path,
    ) {
        let kb = k.div_ceil(32);
        let mt = m.div_ceil(32) * 2;
        let nt = n.div_ceil(32) * 2;
        // B is packed whole (every row block reads all of it); A one row block at a time,
        // just before its blocks are summed, so the packed pair stays in L1 and no packed copy
        // of all of A goes through L2.
        grow(&mut s.a, 2 * kb * TILE);
        grow(&mut s.b, nt * kb * TILE);
        for tj in 0..nt {
            for q in 0..kb {
                let dst = &mut s.b[(tj * kb + q) * TILE..(tj * kb + q + 1) * TILE];
                // SAFETY: dst is one tile; the loads stay inside B's k × n elements.
                unsafe { pack_b_tile(k, n, b, tj * 16, q * 32, dst) };
            }
        }
        let (abuf, pb) = (&mut s.a[..2 * kb * TILE], &s.b[..]);
        let (mb, nb) = (mt / 2, nt / 2);
        // Blocks of 32 output rows are shared out between threads; each element is summed by
        // one thread in one order whatever the thread count.
        let threads = rayon::current_num_threads();
        let shape = Shape { m, n, k, kb, nb };
        let run = |lo: usize, hi: usize, out: &mut [f32], abuf: &mut [u16]| {
            // SAFETY: the packed B holds nt × kb whole tiles, abuf 2 × kb; `out` holds rows
            // lo·32.. of C.
            unsafe {
                if path == super::Bf16Path::Amx {
                    blocks(shape, a, abuf, pb, lo, hi, out, accumulate, epi)
                } else {
                    blocks_dp(shape, a, abuf, pb, lo, hi, out, accumulate, epi)
                }
            }
        };
        if threads > 1 && mb >= 2 && m * n * k >= 1 << 21 {
            use rayon::prelude::*;
            let per = mb.div_ceil(threads);
            c[..m * n]
                .par_chunks_mut(per * 32 * n)
                .enumerate()
                .for_each(|(t, out)| {
                    let mut own = vec![0u16; 2 * kb * TILE];
                    run(t * per, (t * per + per).min(mb), out, &mut own)
                });
        } else {
            run(0, mb, &mut c[..m * n], abuf);
        }
    }

    /// The sizes a block loop needs: C is m × n, k summed in kb blocks of 32, nb column blocks.
    #[derive(Clone, Copy)]
    struct Shape {
        m: usize,
        n: usize,
        k: usize,
        kb: usize,
        nb: usize,
    }

    /// Packs rows 32·bi.. of A (two tile rows, kb tiles each) into `abuf`.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn pack_row_block(sh: Shape, a: MatRef, bi: usize, abuf: &mut [u16]) {
        for h in 0..2 {
            for q in 0..sh.kb {
                let dst = &mut abuf[(h * sh.kb + q) * TILE..(h * sh.kb + q + 1) * TILE];
                // SAFETY: dst is one tile; the loads stay inside A's m × k elements.
                unsafe { pack_a_tile(sh.m, sh.k, a, 32 * bi + 16 * h, q * 32, dst) };
            }
        }
    }

    fn grow(v: &mut Vec<u16>, n: usize) {
        if v.len() < n {
            v.resize(n, 0);
        }
    }

    /// Row blocks lo..hi (32 rows each) of C; `out` starts at row lo·32.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn blocks(
        sh: Shape,
        a: MatRef,
        abuf: &mut [u16],
        pb: &[u16],
        lo: usize,
        hi: usize,
        out: &mut [f32],
        accumulate: bool,
        epi: Epilogue,
    ) {
        let Shape { m, n, kb, nb, .. } = sh;
        configure();
        // Two scratch blocks: the epilogue of one block runs while the tile unit sums the
        // next (its tiles are stored only after that epilogue), so vector and tile work overlap
        // instead of the epilogue's loads waiting on the tile stores just before them.
        let mut t = [[0.0f32; 1024]; 2];
        let mut pending: Option<(usize, usize, usize)> = None;
        // Blocks whose sums are the output as they are go straight to C.
        let direct = matches!(epi, Epilogue::None) && !accumulate;
        let finish = |t: &[f32; 1024], i0: usize, j0: usize, out: &mut [f32]| {
            if i0 + 32 <= m && j0 + 32 <= n {
                // SAFETY: the whole block lies in `out` (and the mask).
                unsafe { store_full(t, i0, j0, n, out, lo * 32, accumulate, epi) };
            } else {
                store_block(t, i0, j0, m, n, out, lo * 32, accumulate, epi);
            }
        };
        let mut slot = 0;
        // Row blocks outermost: one A panel pair (2·kb KB) stays in L1 while B streams from
        // L2, and C (and a mask) is swept row block by row block, in order.
        for bi in lo..hi {
            // SAFETY: abuf holds 2 × kb tiles.
            unsafe { pack_row_block(sh, a, bi, abuf) };
            let a0 = abuf.as_ptr();
            let a1 = abuf[kb * TILE..].as_ptr();
            for bj in 0..nb {
                let b0 = pb[(2 * bj) * kb * TILE..].as_ptr();
                let b1 = pb[(2 * bj + 1) * kb * TILE..].as_ptr();
                let (i0, j0) = (bi * 32, bj * 32);
                // SAFETY: the tile configuration is loaded; each pointer starts kb whole tiles.
                unsafe { kernel_sum(kb, a0, a1, b0, b1) };
                if let Some((ps, pi, pj)) = pending.take() {
                    finish(&t[ps], pi, pj, out);
                }
                if direct && i0 + 32 <= m && j0 + 32 <= n {
                    let at = (i0 - lo * 32) * n + j0;
                    debug_assert!(out.len() >= at + 31 * n + 32);
                    // SAFETY: the 32 × 32 block at `at` (row stride n) lies in `out`.
                    unsafe { kernel_store(out[at..].as_mut_ptr(), n) };
                } else {
                    // SAFETY: t[slot] holds 32 × 32 f32.
                    unsafe { kernel_store(t[slot].as_mut_ptr(), 32) };
                    pending = Some((slot, i0, j0));
                    slot = 1 - slot;
                }
            }
        }
        if let Some((ps, pi, pj)) = pending {
            finish(&t[ps], pi, pj, out);
        }
    }

    /// [`blocks`] with `vdpbf16ps` instead of tiles, for CPUs without AMX: each 16 × 16
    /// quarter of a 32 × 32 block in 16 zmm accumulators, k summed pair by pair in order.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn blocks_dp(
        sh: Shape,
        a: MatRef,
        abuf: &mut [u16],
        pb: &[u16],
        lo: usize,
        hi: usize,
        out: &mut [f32],
        accumulate: bool,
        epi: Epilogue,
    ) {
        let Shape { m, n, kb, nb, .. } = sh;
        let mut t = [0.0f32; 1024];
        for bi in lo..hi {
            // SAFETY: abuf holds 2 × kb tiles.
            unsafe { pack_row_block(sh, a, bi, abuf) };
            for bj in 0..nb {
                for (ti, tj) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                    let a = &abuf[ti * kb * TILE..(ti + 1) * kb * TILE];
                    let b = &pb[(2 * bj + tj) * kb * TILE..(2 * bj + tj + 1) * kb * TILE];
                    let mut acc = [_mm512_setzero_ps(); 16];
                    debug_assert!(a.len() == kb * TILE && b.len() == kb * TILE);
                    let (ap, bp) = (a.as_ptr().cast::<i32>(), b.as_ptr());
                    for q in 0..kb {
                        for p in 0..16 {
                            // SAFETY: tile q's pair row p of B is 32 u16 inside `b`; each A pair
                            // (row r, pair p of tile q) is one aligned-enough i32 inside `a`
                            // (unaligned reads).
                            unsafe {
                                let bv = _mm512_loadu_si512(bp.add(q * TILE + 32 * p).cast());
                                let bv: __m512bh = std::mem::transmute(bv);
                                for (r, acc_r) in acc.iter_mut().enumerate() {
                                    let pair = ap.add((q * TILE + 32 * r) / 2 + p).read_unaligned();
                                    let av: __m512bh = std::mem::transmute(_mm512_set1_epi32(pair));
                                    *acc_r = _mm512_dpbf16_ps(*acc_r, av, bv);
                                }
                            }
                        }
                    }
                    for (r, acc_r) in acc.iter().enumerate() {
                        // SAFETY: row 16·ti + r, columns 16·tj.. of the 32 × 32 scratch block.
                        unsafe {
                            _mm512_storeu_ps(
                                t.as_mut_ptr().add(32 * (16 * ti + r) + 16 * tj),
                                *acc_r,
                            )
                        };
                    }
                }
                let (i0, j0) = (bi * 32, bj * 32);
                if i0 + 32 <= m && j0 + 32 <= n {
                    // SAFETY: the whole block lies in `out` (and the mask).
                    unsafe { store_full(&t, i0, j0, n, out, lo * 32, accumulate, epi) };
                } else {
                    store_block(&t, i0, j0, m, n, out, lo * 32, accumulate, epi);
                }
            }
        }
    }

    /// `store_block` for a whole 32 × 32 block, 16 lanes at a time.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn store_full(
        t: &[f32; 1024],
        i0: usize,
        j0: usize,
        n: usize,
        c: &mut [f32],
        row0: usize,
        accumulate: bool,
        epi: Epilogue,
    ) {
        debug_assert!(c.len() >= (i0 + 31 - row0) * n + j0 + 32);
        // SAFETY (caller): rows i0..i0+32, columns j0..j0+32 of C (and of the mask) exist.
        unsafe {
            let zero = _mm512_setzero_ps();
            let (b0, b1) = match epi {
                Epilogue::Bias(b) | Epilogue::BiasRelu(b) => (
                    _mm512_loadu_ps(b.as_ptr().add(j0)),
                    _mm512_loadu_ps(b.as_ptr().add(j0 + 16)),
                ),
                _ => (zero, zero),
            };
            for r in 0..32 {
                let dst = c.as_mut_ptr().add((i0 + r - row0) * n + j0);
                for (h, bias) in [(0, b0), (16, b1)] {
                    let mut v = _mm512_loadu_ps(t.as_ptr().add(32 * r + h));
                    if accumulate {
                        v = _mm512_add_ps(_mm512_loadu_ps(dst.add(h)), v);
                    }
                    v = match epi {
                        Epilogue::None => v,
                        Epilogue::Bias(_) => _mm512_add_ps(v, bias),
                        Epilogue::BiasRelu(_) => _mm512_max_ps(_mm512_add_ps(v, bias), zero),
                        Epilogue::MaskBy(mask) => {
                            let mm = _mm512_loadu_ps(mask.as_ptr().add((i0 + r) * n + j0 + h));
                            let keep = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(mm, zero);
                            _mm512_maskz_mov_ps(keep, v)
                        }
                    };
                    _mm512_storeu_ps(dst.add(h), v);
                }
            }
        }
    }

    thread_local! {
        /// Whether this thread has loaded the tile configuration (it stays loaded: every
        /// product uses the same one, and nothing else in the process uses tiles).
        static CONFIGURED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }

    /// Loads the tile configuration on this thread once: palette 1, all eight tiles
    /// 16 rows × 64 bytes.
    fn configure() {
        if CONFIGURED.get() {
            return;
        }
        let mut cfg = [0u8; 64];
        cfg[0] = 1;
        for t in 0..8 {
            cfg[16 + 2 * t] = 64;
            cfg[48 + t] = 16;
        }
        // SAFETY: a valid palette-1 configuration; AMX was granted before any product ran.
        unsafe { asm!("ldtilecfg [{}]", in(reg) cfg.as_ptr(), options(nostack, readonly)) };
        CONFIGURED.set(true);
    }

    /// tmm0..tmm3 = the 32×32 block Σ over kb k blocks of [A0; A1]·[B0 B1] (tmm0, tmm1 the
    /// top row of tiles). Tile registers live across `asm!` blocks: nothing else in the
    /// process uses them.
    #[inline(always)]
    unsafe fn kernel_sum(
        kb: usize,
        a0: *const u16,
        a1: *const u16,
        b0: *const u16,
        b1: *const u16,
    ) {
        // SAFETY (caller): the tile configuration is loaded; pointers cover kb tiles each.
        unsafe {
            asm!(
                "tilezero tmm0",
                "tilezero tmm1",
                "tilezero tmm2",
                "tilezero tmm3",
                "2:",
                "tileloadd tmm4, [{a0} + {s64}*1]",
                "tileloadd tmm6, [{b0} + {s64}*1]",
                "tileloadd tmm5, [{a1} + {s64}*1]",
                "tileloadd tmm7, [{b1} + {s64}*1]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tdpbf16ps tmm1, tmm4, tmm7",
                "tdpbf16ps tmm2, tmm5, tmm6",
                "tdpbf16ps tmm3, tmm5, tmm7",
                "add {a0}, 1024",
                "add {a1}, 1024",
                "add {b0}, 1024",
                "add {b1}, 1024",
                "dec {kb}",
                "jnz 2b",
                a0 = inout(reg) a0 => _,
                a1 = inout(reg) a1 => _,
                b0 = inout(reg) b0 => _,
                b1 = inout(reg) b1 => _,
                kb = inout(reg) kb => _,
                s64 = in(reg) 64usize,
                options(nostack, readonly),
            );
        }
    }

    /// Stores tmm0..tmm3 as the 32×32 f32 block at `tp` (row stride `ld` floats).
    #[inline(always)]
    unsafe fn kernel_store(tp: *mut f32, ld: usize) {
        // SAFETY (caller): the block at tp lies in writable memory.
        unsafe {
            asm!(
                "tilestored [{t0} + {ld4}*1], tmm0",
                "tilestored [{t1} + {ld4}*1], tmm1",
                "tilestored [{t2} + {ld4}*1], tmm2",
                "tilestored [{t3} + {ld4}*1], tmm3",
                ld4 = in(reg) ld * 4,
                t0 = in(reg) tp,
                t1 = in(reg) tp.add(16),
                t2 = in(reg) tp.add(16 * ld),
                t3 = in(reg) tp.add(16 * ld + 16),
                options(nostack),
            );
        }
    }

    /// Loads `count` (≤ 16) floats from `src` at `at` (zeros past them; all zeros when
    /// `count` is 0).
    #[inline(always)]
    unsafe fn load(src: &[f32], at: usize, count: usize) -> __m512 {
        let count = count.min(16);
        let mask: __mmask16 = ((1u32 << count) - 1) as u16;
        debug_assert!(count == 0 || at + count <= src.len());
        // SAFETY: the mask covers count elements from `at`, all inside `src`; a zero mask
        // reads nothing.
        unsafe { _mm512_maskz_loadu_ps(mask, src.as_ptr().wrapping_add(at)) }
    }

    /// 32 bf16: the low 16 from `lo`, the high 16 from `hi`.
    #[inline(always)]
    unsafe fn cvt(lo: __m512, hi: __m512) -> __m512i {
        // SAFETY: same-size reinterpretation of a vector register.
        unsafe { std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo)) }
    }

    /// 16 lo and 16 hi bf16 lanes (as `cvt` packs them) reordered into 16 (lo, hi) pairs.
    #[inline(always)]
    unsafe fn interleave(v: __m512i) -> __m512i {
        // SAFETY: register-only intrinsics of AVX-512BW, which every caller enables.
        unsafe {
            let idx = _mm512_set_epi16(
                31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5,
                20, 4, 19, 3, 18, 2, 17, 1, 16, 0,
            );
            _mm512_permutexvar_epi16(idx, v)
        }
    }

    /// Stores 32 bf16 as row r of the tile at `dst`.
    #[inline(always)]
    unsafe fn put(dst: &mut [u16], r: usize, v: __m512i) {
        debug_assert!(dst.len() >= 32 * r + 32);
        // SAFETY: row r is dst[32r..32r+32].
        unsafe { _mm512_storeu_si512(dst.as_mut_ptr().add(32 * r).cast(), v) };
    }

    /// Writes the transpose of the 16 × 16 matrix of 32-bit lanes in `m` (row i at
    /// m[16i..16i+16]) as the 16 rows of the tile at `dst`.
    #[inline(always)]
    pub(super) unsafe fn transpose_into(m: &[u32; 256], dst: &mut [u16]) {
        // SAFETY: 16 loads inside `m`, register shuffles, 16 stores inside the tile.
        unsafe {
            let ld = |i: usize| _mm512_loadu_si512(m.as_ptr().add(16 * i).cast());
            let (r0, r1, r2, r3) = (ld(0), ld(1), ld(2), ld(3));
            let (r4, r5, r6, r7) = (ld(4), ld(5), ld(6), ld(7));
            let (r8, r9, ra, rb) = (ld(8), ld(9), ld(10), ld(11));
            let (rc, rd, re, rf) = (ld(12), ld(13), ld(14), ld(15));
            // 32-bit, then 64-bit interleaves within 128-bit lanes.
            let (t0, t1) = (_mm512_unpacklo_epi32(r0, r1), _mm512_unpackhi_epi32(r0, r1));
            let (t2, t3) = (_mm512_unpacklo_epi32(r2, r3), _mm512_unpackhi_epi32(r2, r3));
            let (t4, t5) = (_mm512_unpacklo_epi32(r4, r5), _mm512_unpackhi_epi32(r4, r5));
            let (t6, t7) = (_mm512_unpacklo_epi32(r6, r7), _mm512_unpackhi_epi32(r6, r7));
            let (t8, t9) = (_mm512_unpacklo_epi32(r8, r9), _mm512_unpackhi_epi32(r8, r9));
            let (ta, tb) = (_mm512_unpacklo_epi32(ra, rb), _mm512_unpackhi_epi32(ra, rb));
            let (tc, td) = (_mm512_unpacklo_epi32(rc, rd), _mm512_unpackhi_epi32(rc, rd));
            let (te, tf) = (_mm512_unpacklo_epi32(re, rf), _mm512_unpackhi_epi32(re, rf));
            let (u0, u1) = (_mm512_unpacklo_epi64(t0, t2), _mm512_unpackhi_epi64(t0, t2));
            let (u2, u3) = (_mm512_unpacklo_epi64(t1, t3), _mm512_unpackhi_epi64(t1, t3));
            let (u4, u5) = (_mm512_unpacklo_epi64(t4, t6), _mm512_unpackhi_epi64(t4, t6));
            let (u6, u7) = (_mm512_unpacklo_epi64(t5, t7), _mm512_unpackhi_epi64(t5, t7));
            let (u8, u9) = (_mm512_unpacklo_epi64(t8, ta), _mm512_unpackhi_epi64(t8, ta));
            let (ua, ub) = (_mm512_unpacklo_epi64(t9, tb), _mm512_unpackhi_epi64(t9, tb));
            let (uc, ud) = (_mm512_unpacklo_epi64(tc, te), _mm512_unpackhi_epi64(tc, te));
            let (ue, uf) = (_mm512_unpacklo_epi64(td, tf), _mm512_unpackhi_epi64(td, tf));
            // 128-bit lanes: two rounds of shuffles across the four lanes.
            let (v0, v4) = (
                _mm512_shuffle_i32x4::<0x88>(u0, u4),
                _mm512_shuffle_i32x4::<0xdd>(u0, u4),
            );
            let (v1, v5) = (
                _mm512_shuffle_i32x4::<0x88>(u1, u5),
                _mm512_shuffle_i32x4::<0xdd>(u1, u5),
            );
            let (v2, v6) = (
                _mm512_shuffle_i32x4::<0x88>(u2, u6),
                _mm512_shuffle_i32x4::<0xdd>(u2, u6),
            );
            let (v3, v7) = (
                _mm512_shuffle_i32x4::<0x88>(u3, u7),
                _mm512_shuffle_i32x4::<0xdd>(u3, u7),
            );
            let (v8, vc) = (
                _mm512_shuffle_i32x4::<0x88>(u8, uc),
                _mm512_shuffle_i32x4::<0xdd>(u8, uc),
            );
            let (v9, vd) = (
                _mm512_shuffle_i32x4::<0x88>(u9, ud),
                _mm512_shuffle_i32x4::<0xdd>(u9, ud),
            );
            let (va, ve) = (
                _mm512_shuffle_i32x4::<0x88>(ua, ue),
                _mm512_shuffle_i32x4::<0xdd>(ua, ue),
            );
            let (vb, vf) = (
                _mm512_shuffle_i32x4::<0x88>(ub, uf),
                _mm512_shuffle_i32x4::<0xdd>(ub, uf),
            );
            let lo = [v0, v1, v2, v3, v4, v5, v6, v7];
            let hi = [v8, v9, va, vb, vc, vd, ve, vf];
            for i in 0..8 {
                put(dst, i, _mm512_shuffle_i32x4::<0x88>(lo[i], hi[i]));
                put(dst, 8 + i, _mm512_shuffle_i32x4::<0xdd>(lo[i], hi[i]));
            }
        }
    }

    /// Stores `v` as row i of the 16 × 16 lane matrix `m`.
    #[inline(always)]
    unsafe fn put_lanes(m: *mut [u32; 256], i: usize, v: __m512i) {
        debug_assert!(i < 16);
        // SAFETY (caller): m points to 256 writable lanes; row i is lanes 16i..16i+16.
        unsafe { _mm512_storeu_si512(m.cast::<u32>().add(16 * i).cast(), v) };
    }

    /// A tile: rows i0..i0+16, k k0..k0+32 of A as bf16 (zeros outside m × k).
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn pack_a_tile(m: usize, k: usize, a: MatRef, i0: usize, k0: usize, dst: &mut [u16]) {
        let kn = k.saturating_sub(k0);
        let mn = m.saturating_sub(i0).min(16);
        if a.cs == 1 {
            // Row-major A: each tile row is 32 consecutive elements of one row.
            for r in 0..16 {
                let at = (i0 + r) * a.rs + k0;
                let (c0, c1) = if r < mn {
                    (kn.min(16), kn.saturating_sub(16))
                } else {
                    (0, 0)
                };
                // SAFETY: loads stay inside row i's first k elements.
                unsafe { put(dst, r, cvt(load(a.data, at, c0), load(a.data, at + 16, c1))) };
            }
        } else if a.rs == 1 {
            // Transposed A: the 16 rows of a tile are contiguous at each k. Pair k steps 2p and
            // 2p+1 into 16 (i) 32-bit lanes, then transpose to 16 rows of 16 pairs.
            // Every row is written below before it is read: no need to clear it.
            let mut lanes = std::mem::MaybeUninit::<[u32; 256]>::uninit();
            for p in 0..16 {
                let (ka, kb) = (k0 + 2 * p, k0 + 2 * p + 1);
                let ca = if ka < k { mn } else { 0 };
                let cb = if kb < k { mn } else { 0 };
                // SAFETY: loads stay inside columns ka / kb's first m elements.
                unsafe {
                    let lo = load(a.data, ka * a.cs + i0, ca);
                    let hi = load(a.data, kb * a.cs + i0, cb);
                    put_lanes(lanes.as_mut_ptr(), p, interleave(cvt(lo, hi)));
                }
            }
            // SAFETY: all 16 rows of `lanes` were written above; dst is one tile.
            unsafe { transpose_into(lanes.assume_init_ref(), dst) };
        } else {
            for r in 0..16 {
                for kk in 0..32 {
                    let (i, kx) = (i0 + r, k0 + kk);
                    dst[32 * r + kk] = if i < m && kx < k {
                        to_bf16(a.data[i * a.rs + kx * a.cs])
                    } else {
                        0
                    };
                }
            }
        }
    }

    /// B tile: k k0..k0+32 (as 16 pairs), columns j0..j0+16 of B in VNNI order.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn pack_b_tile(k: usize, n: usize, b: MatRef, j0: usize, k0: usize, dst: &mut [u16]) {
        let nn = n.saturating_sub(j0).min(16);
        let kn = k.saturating_sub(k0);
        if b.cs == 1 {
            // Row-major B: interleave rows 2p and 2p+1.
            for p in 0..16 {
                let (ka, kb) = (k0 + 2 * p, k0 + 2 * p + 1);
                let ca = if ka < k { nn } else { 0 };
                let cb = if kb < k { nn } else { 0 };
                // SAFETY: loads stay inside rows ka / kb's first n elements.
                unsafe {
                    let lo = load(b.data, ka * b.rs + j0, ca);
                    let hi = load(b.data, kb * b.rs + j0, cb);
                    put(dst, p, interleave(cvt(lo, hi)));
                }
            }
        } else if b.rs == 1 {
            // Transposed B: column j's 32 k values are contiguous and already in pair order;
            // transpose 16 columns × 16 pairs to 16 pair rows × 16 columns.
            // Every row is written below before it is read: no need to clear it.
            let mut lanes = std::mem::MaybeUninit::<[u32; 256]>::uninit();
            for j in 0..16 {
                let at = (j0 + j) * b.cs + k0;
                let (c0, c1) = if j < nn {
                    (kn.min(16), kn.saturating_sub(16))
                } else {
                    (0, 0)
                };
                // SAFETY: loads stay inside column j's first k elements.
                unsafe {
                    let v = cvt(load(b.data, at, c0), load(b.data, at + 16, c1));
                    put_lanes(lanes.as_mut_ptr(), j, v);
                }
            }
            // SAFETY: all 16 rows of `lanes` were written above; dst is one tile.
            unsafe { transpose_into(lanes.assume_init_ref(), dst) };
        } else {
            for p in 0..16 {
                for e in 0..32 {
                    let (kx, j) = (k0 + 2 * p + e % 2, j0 + e / 2);
                    dst[32 * p + e] = if kx < k && j < n {
                        to_bf16(b.data[kx * b.rs + j * b.cs])
                    } else {
                        0
                    };
                }
            }
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn transpose_into_transposes() {
            if !std::is_x86_feature_detected!("avx512f") {
                return;
            }
            let src: Vec<u32> = (0..256).collect();
            let m: [u32; 256] = src.try_into().unwrap();
            let mut dst = [0u16; 512];
            unsafe { transpose_into(&m, &mut dst) };
            for i in 0..16 {
                for j in 0..16 {
                    let lane = dst[32 * i + 2 * j] as u32 | (dst[32 * i + 2 * j + 1] as u32) << 16;
                    assert_eq!(lane, (16 * j + i) as u32, "row {i} col {j}");
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_to_nearest_even() {
        assert_eq!(to_bf16(1.0), 0x3f80);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties to even (1.0).
        assert_eq!(to_bf16(1.0 + 1.0 / 256.0), 0x3f80);
        // 1 + 3·2^-8 ties up to the even 1 + 2^-6.
        assert_eq!(to_bf16(1.0 + 3.0 / 256.0), 0x3f82);
        assert_eq!(from_bf16(to_bf16(-2.5)), -2.5);
        assert!(from_bf16(to_bf16(f32::NAN)).is_nan());
        assert_eq!(from_bf16(to_bf16(f32::INFINITY)), f32::INFINITY);
        assert_eq!(to_bf16(f32::MIN_POSITIVE / 4.0), 0);
    }

    use crate::learn::gemm::{Workspace, gemm};

    /// Σ_k bf16(A)·bf16(B) in f64, and Σ_k |·| (the scale of f32 summation error).
    fn naive(m: usize, n: usize, k: usize, a: MatRef, b: MatRef) -> (Vec<f64>, Vec<f64>) {
        let r = |x: f32| from_bf16(to_bf16(x)) as f64;
        let mut c = vec![0.0; m * n];
        let mut s = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                for kk in 0..k {
                    let p = r(a.data[i * a.rs + kk * a.cs]) * r(b.data[kk * b.rs + j * b.cs]);
                    c[i * n + j] += p;
                    s[i * n + j] += p.abs();
                }
            }
        }
        (c, s)
    }

    /// A product C = [C +] A·B with an epilogue, by some path.
    type Product<'a> =
        &'a mut dyn FnMut(usize, usize, usize, MatRef, MatRef, &mut [f32], bool, Epilogue);

    /// Checks `product` against the f64 sum of the rounded operands on odd shapes and every
    /// layout, and that it rounded.
    fn check_against_rounded_inputs(product: Product) {
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        let mut rounded_somewhere = false;
        for &(m, n, k) in &[
            (16, 16, 32),
            (17, 33, 45),
            (64, 256, 256),
            (256, 64, 100),
            (40, 20, 300),
            (5, 300, 64),
            (100, 3, 64),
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
                let (want, scale) = naive(m, n, k, am, bm);
                let mut c = vec![0.25f32; m * n];
                let epi = Epilogue::BiasRelu(&bias);
                product(m, n, k, am, bm, &mut c, true, epi);
                let bf16 = takes_bf16(m, n, k);
                for i in 0..m * n {
                    let w = (want[i] + 0.25 + bias[i % n] as f64).max(0.0);
                    let err = (c[i] as f64 - w).abs();
                    if bf16 {
                        assert!(
                            err <= 1e-6 * scale[i] + 1e-6,
                            "{m}x{n}x{k} {ta} {tb} at {i}: {} vs {w}",
                            c[i]
                        );
                    }
                    rounded_somewhere |= err > 1e-3;
                }
                let mask: Vec<f32> = (0..m * n).map(|i| (i % 3) as f32 - 0.5).collect();
                product(m, n, k, am, bm, &mut c, false, Epilogue::MaskBy(&mask));
                for i in 0..m * n {
                    let w = if mask[i] > 0.0 { want[i] } else { 0.0 };
                    if bf16 {
                        let err = (c[i] as f64 - w).abs();
                        assert!(
                            err <= 1e-6 * scale[i] + 1e-6,
                            "mask {m}x{n}x{k} {ta} {tb} at {i}"
                        );
                    }
                }
            }
        }
        assert!(rounded_somewhere, "the bf16 path did not round its inputs");
    }

    #[test]
    fn bf16_products_match_rounded_inputs_for_every_layout_and_odd_shapes() {
        let mut ws = Workspace::new(Precision::Bf16);
        check_against_rounded_inputs(&mut |m, n, k, a, b, c, acc, epi| {
            gemm(m, n, k, a, b, c, acc, epi, &mut ws)
        });
    }

    /// The AVX-512-BF16 kernel, called directly (this machine's products take AMX).
    #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
    #[test]
    fn the_avx512_bf16_kernel_matches_rounded_inputs_too() {
        if !super::amx::has_avx512_bf16() {
            eprintln!("skipped: no AVX-512-BF16 here");
            return;
        }
        let mut s = Bf16Scratch::default();
        check_against_rounded_inputs(&mut |m, n, k, a, b, c, acc, epi| {
            if takes_bf16(m, n, k) {
                // SAFETY: the CPU has avx512f, avx512bw and avx512-bf16 (checked above).
                unsafe {
                    super::amx::gemm(m, n, k, a, b, c, acc, epi, &mut s, Bf16Path::Avx512Bf16)
                }
            } else {
                gemm(m, n, k, a, b, c, acc, epi, &mut Workspace::default())
            }
        });
    }

    #[test]
    fn bf16_threads_share_the_work_without_changing_a_bit() {
        let (m, n, k) = (300, 256, 96);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
            .collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 104729) % 1000) as f32 / 1000.0 - 0.5)
            .collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut c = vec![0.0f32; m * n];
                let mut ws = Workspace::new(Precision::Bf16);
                let (am, bm) = (MatRef::rows(&a, k), MatRef::rows(&b, n));
                gemm(m, n, k, am, bm, &mut c, false, Epilogue::None, &mut ws);
                c
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }
}
