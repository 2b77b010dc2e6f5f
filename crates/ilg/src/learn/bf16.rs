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

use super::gemm::{Epilogue, MatRef};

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
    /// Operands rounded to bf16, then the f32 kernels.
    Emulated,
}

/// Products with fewer rows or columns than this, or a shorter k, stay f32: a tile would be
/// mostly padding, and these (input and output layers) cost little.
pub const MIN_MN: usize = 16;
/// See [`MIN_MN`].
pub const MIN_K: usize = 32;

/// Detects AMX once per process and asks Linux for permission to use the tile data
/// (`arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)`); without both, bf16 is emulated.
/// `ILG_NO_AMX=1` forces the emulated path (to compare the two).
pub fn bf16_path() -> Bf16Path {
    static PATH: OnceLock<Bf16Path> = OnceLock::new();
    *PATH.get_or_init(|| {
        if std::env::var_os("ILG_NO_AMX").is_some_and(|v| v == "1") {
            return Bf16Path::Emulated;
        }
        #[cfg(all(target_arch = "x86_64", target_os = "linux"))]
        if amx::available() {
            return Bf16Path::Amx;
        }
        Bf16Path::Emulated
    })
}

/// One line saying which kernels the products of each precision use here.
pub fn kernel_report() -> String {
    let f32_path = if cfg!(target_arch = "x86_64") && std::is_x86_feature_detected!("avx512f") {
        "AVX-512 f32"
    } else {
        "portable f32"
    };
    let bf16 = match bf16_path() {
        Bf16Path::Amx => "AMX tiles (tdpbf16ps, bf16 in, f32 accumulate)",
        Bf16Path::Emulated => "emulated (operands rounded to bf16, f32 kernels; no AMX here)",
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
    if bf16_path() == Bf16Path::Amx {
        // SAFETY: the AMX path is only chosen after CPUID reported amx-tile, amx-bf16 and
        // avx512-bf16 and the kernel granted the tile data permission.
        return unsafe { amx::gemm(m, n, k, a, b, c, accumulate, epi, s) };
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
/// top-left element is (i0, j0) of the m×n output `c`.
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
    let rows = 32.min(m - i0);
    let cols = 32.min(n - j0);
    for r in 0..rows {
        let i = i0 + r;
        let dst = &mut c[(i - row0) * n + j0..(i - row0) * n + j0 + cols];
        let src = &t[r * 32..r * 32 + cols];
        match epi {
            Epilogue::None => {
                if accumulate {
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
                } else {
                    dst.copy_from_slice(src);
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
            Epilogue::MaskBy(mask) => {
                let mask = &mask[i * n + j0..i * n + j0 + cols];
                for ((d, s), mm) in dst.iter_mut().zip(src).zip(mask) {
                    let v = if accumulate { *d + s } else { *s };
                    *d = if *mm > 0.0 { v } else { 0.0 };
                }
            }
        }
    }
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
mod amx {
    //! The AMX path: detection, packing, the 2×2-tile kernel.
    use std::arch::asm;
    use std::arch::x86_64::*;

    use super::{Bf16Scratch, Epilogue, MatRef, store_block, to_bf16};

    /// `arch_prctl` codes (linux/arch/x86/include/uapi/asm/prctl.h) and the XSAVE feature
    /// number of the tile data.
    const SYS_ARCH_PRCTL: i64 = 158;
    const ARCH_REQ_XCOMP_PERM: i64 = 0x1023;
    const XFEATURE_XTILEDATA: i64 = 18;

    /// CPUID says amx-tile, amx-bf16 and avx512-bf16, and Linux grants the tile data.
    pub(super) fn available() -> bool {
        // CPUID leaf 7, subleaf 0: EDX bit 22 amx-bf16, bit 24 amx-tile.
        let leaf7 = __cpuid_count(7, 0);
        let amx_bf16 = leaf7.edx >> 22 & 1 == 1;
        let amx_tile = leaf7.edx >> 24 & 1 == 1;
        let avx512 = std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512bf16");
        if !(amx_bf16 && amx_tile && avx512) {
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
    ) {
        let kb = k.div_ceil(32);
        let mt = m.div_ceil(32) * 2;
        let nt = n.div_ceil(32) * 2;
        grow(&mut s.a, mt * kb * TILE);
        grow(&mut s.b, nt * kb * TILE);
        for ti in 0..mt {
            for q in 0..kb {
                let dst = &mut s.a[(ti * kb + q) * TILE..(ti * kb + q + 1) * TILE];
                // SAFETY: dst is one tile; the loads stay inside A's m × k elements.
                unsafe { pack_a_tile(m, k, a, ti * 16, q * 32, dst) };
            }
        }
        for tj in 0..nt {
            for q in 0..kb {
                let dst = &mut s.b[(tj * kb + q) * TILE..(tj * kb + q + 1) * TILE];
                // SAFETY: dst is one tile; the loads stay inside B's k × n elements.
                unsafe { pack_b_tile(k, n, b, tj * 16, q * 32, dst) };
            }
        }
        let (pa, pb) = (&s.a[..], &s.b[..]);
        let (mb, nb) = (mt / 2, nt / 2);
        // Blocks of 32 output rows are shared out between threads; each element is summed by
        // one thread in one order whatever the thread count.
        let threads = rayon::current_num_threads();
        let run = |lo: usize, hi: usize, out: &mut [f32]| {
            // SAFETY: the packed panels hold mt × kb and nt × kb whole tiles; `out` holds rows
            // lo·32.. of C.
            unsafe { blocks(m, n, kb, nb, pa, pb, lo, hi, out, accumulate, epi) }
        };
        if threads > 1 && mb >= 2 && m * n * k >= 1 << 21 {
            use rayon::prelude::*;
            let per = mb.div_ceil(threads);
            c[..m * n]
                .par_chunks_mut(per * 32 * n)
                .enumerate()
                .for_each(|(t, out)| run(t * per, (t * per + per).min(mb), out));
        } else {
            run(0, mb, &mut c[..m * n]);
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
        m: usize,
        n: usize,
        kb: usize,
        nb: usize,
        pa: &[u16],
        pb: &[u16],
        lo: usize,
        hi: usize,
        out: &mut [f32],
        accumulate: bool,
        epi: Epilogue,
    ) {
        // Palette 1, all eight tiles 16 rows × 64 bytes.
        let mut cfg = [0u8; 64];
        cfg[0] = 1;
        for t in 0..8 {
            cfg[16 + 2 * t] = 64;
            cfg[48 + t] = 16;
        }
        let mut t = [0.0f32; 1024];
        // SAFETY: a valid palette-1 configuration.
        unsafe { asm!("ldtilecfg [{}]", in(reg) cfg.as_ptr(), options(nostack, readonly)) };
        // Column blocks outermost: one B panel pair (2·kb KB) stays in L1 while A streams.
        for bj in 0..nb {
            let b0 = pb[(2 * bj) * kb * TILE..].as_ptr();
            let b1 = pb[(2 * bj + 1) * kb * TILE..].as_ptr();
            for bi in lo..hi {
                let a0 = pa[(2 * bi) * kb * TILE..].as_ptr();
                let a1 = pa[(2 * bi + 1) * kb * TILE..].as_ptr();
                // SAFETY: each pointer starts kb whole tiles; t holds 32 × 32 f32.
                unsafe { kernel(kb, a0, a1, b0, b1, &mut t) };
                store_block(&t, bi * 32, bj * 32, m, n, out, lo * 32, accumulate, epi);
            }
        }
        // SAFETY: releases the tile state set above (so context switches stay cheap).
        unsafe { asm!("tilerelease", options(nostack, nomem)) };
    }

    /// t (32×32, row stride 128 bytes) = Σ over kb k blocks of [A0; A1]·[B0 B1].
    #[inline(always)]
    unsafe fn kernel(
        kb: usize,
        a0: *const u16,
        a1: *const u16,
        b0: *const u16,
        b1: *const u16,
        t: &mut [f32; 1024],
    ) {
        let tp = t.as_mut_ptr();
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
                "tilestored [{t} + {s128}*1], tmm0",
                "tilestored [{t1} + {s128}*1], tmm1",
                "tilestored [{t2} + {s128}*1], tmm2",
                "tilestored [{t3} + {s128}*1], tmm3",
                a0 = inout(reg) a0 => _,
                a1 = inout(reg) a1 => _,
                b0 = inout(reg) b0 => _,
                b1 = inout(reg) b1 => _,
                kb = inout(reg) kb => _,
                s64 = in(reg) 64usize,
                s128 = in(reg) 128usize,
                t = in(reg) tp,
                t1 = in(reg) tp.add(16),
                t2 = in(reg) tp.add(512),
                t3 = in(reg) tp.add(528),
                options(nostack),
            );
        }
    }

    /// Loads `count` (≤ 16) floats from `src` (zeros past them), or zeros when `count` is 0.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn load(src: &[f32], at: usize, count: usize) -> __m512 {
        if count == 0 {
            return _mm512_setzero_ps();
        }
        let count = count.min(16);
        let mask: __mmask16 = if count == 16 {
            0xffff
        } else {
            (1u16 << count) - 1
        };
        debug_assert!(at + count <= src.len());
        // SAFETY: the mask covers count elements from `at`, all inside `src`.
        unsafe { _mm512_maskz_loadu_ps(mask, src.as_ptr().add(at)) }
    }

    /// 32 bf16: the low 16 from `lo`, the high 16 from `hi`.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn cvt(lo: __m512, hi: __m512) -> __m512i {
        // SAFETY: same-size reinterpretation of a vector register.
        unsafe { std::mem::transmute::<__m512bh, __m512i>(_mm512_cvtne2ps_pbh(hi, lo)) }
    }

    /// 16 lo and 16 hi bf16 lanes (as `cvt` packs them) reordered into 16 (lo, hi) pairs.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn interleave(v: __m512i) -> __m512i {
        let idx = _mm512_set_epi16(
            31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8, 23, 7, 22, 6, 21, 5, 20,
            4, 19, 3, 18, 2, 17, 1, 16, 0,
        );
        _mm512_permutexvar_epi16(idx, v)
    }

    /// Transposes 16 rows of 16 32-bit lanes in place.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    pub(super) unsafe fn transpose16(r: &mut [__m512i; 16]) {
        let mut t = [_mm512_setzero_si512(); 16];
        for i in 0..8 {
            t[2 * i] = _mm512_unpacklo_epi32(r[2 * i], r[2 * i + 1]);
            t[2 * i + 1] = _mm512_unpackhi_epi32(r[2 * i], r[2 * i + 1]);
        }
        for g in 0..4 {
            let b = 4 * g;
            r[b] = _mm512_unpacklo_epi64(t[b], t[b + 2]);
            r[b + 1] = _mm512_unpackhi_epi64(t[b], t[b + 2]);
            r[b + 2] = _mm512_unpacklo_epi64(t[b + 1], t[b + 3]);
            r[b + 3] = _mm512_unpackhi_epi64(t[b + 1], t[b + 3]);
        }
        for h in 0..2 {
            let b = 8 * h;
            for i in 0..4 {
                t[b + i] = _mm512_shuffle_i32x4::<0x88>(r[b + i], r[b + 4 + i]);
                t[b + 4 + i] = _mm512_shuffle_i32x4::<0xdd>(r[b + i], r[b + 4 + i]);
            }
        }
        for i in 0..8 {
            r[i] = _mm512_shuffle_i32x4::<0x88>(t[i], t[8 + i]);
            r[8 + i] = _mm512_shuffle_i32x4::<0xdd>(t[i], t[8 + i]);
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn store_rows(rows: &[__m512i; 16], dst: &mut [u16]) {
        debug_assert!(dst.len() >= 512);
        for (r, v) in rows.iter().enumerate() {
            // SAFETY: row r is dst[32r..32r+32], inside dst.
            unsafe { _mm512_storeu_si512(dst.as_mut_ptr().add(32 * r).cast(), *v) };
        }
    }

    /// A tile: rows i0..i0+16, k k0..k0+32 of A as bf16 (zeros outside m × k).
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn pack_a_tile(m: usize, k: usize, a: MatRef, i0: usize, k0: usize, dst: &mut [u16]) {
        let mut rows = [_mm512_setzero_si512(); 16];
        let kn = k.saturating_sub(k0);
        if a.cs == 1 {
            // Row-major A: each tile row is 32 consecutive elements of one row.
            for (r, row) in rows.iter_mut().enumerate() {
                let i = i0 + r;
                if i < m {
                    let at = i * a.rs + k0;
                    // SAFETY: loads stay inside row i's first k elements.
                    unsafe {
                        *row = cvt(
                            load(a.data, at, kn.min(16)),
                            load(a.data, at + 16, kn.saturating_sub(16)),
                        );
                    }
                }
            }
        } else if a.rs == 1 {
            // Transposed A: the 16 rows of a tile are contiguous at each k. Pair k steps 2p and
            // 2p+1 into 16 (i) 32-bit lanes, then transpose to 16 rows of 16 pairs.
            let mn = m.saturating_sub(i0).min(16);
            for (p, row) in rows.iter_mut().enumerate() {
                let (ka, kb) = (k0 + 2 * p, k0 + 2 * p + 1);
                // SAFETY: loads stay inside column ka / kb's first m elements.
                unsafe {
                    let lo = if ka < k {
                        load(a.data, ka * a.cs + i0, mn)
                    } else {
                        _mm512_setzero_ps()
                    };
                    let hi = if kb < k {
                        load(a.data, kb * a.cs + i0, mn)
                    } else {
                        _mm512_setzero_ps()
                    };
                    *row = interleave(cvt(lo, hi));
                }
            }
            // SAFETY: plain register shuffles.
            unsafe { transpose16(&mut rows) };
        } else {
            for (r, row) in rows.iter_mut().enumerate() {
                let mut v = [0u16; 32];
                for (kk, x) in v.iter_mut().enumerate() {
                    let (i, kx) = (i0 + r, k0 + kk);
                    if i < m && kx < k {
                        *x = to_bf16(a.data[i * a.rs + kx * a.cs]);
                    }
                }
                // SAFETY: 64 bytes read from a 64-byte array.
                *row = unsafe { _mm512_loadu_si512(v.as_ptr().cast()) };
            }
        }
        // SAFETY: dst is one 512-element tile.
        unsafe { store_rows(&rows, dst) };
    }

    /// B tile: k k0..k0+32 (as 16 pairs), columns j0..j0+16 of B in VNNI order.
    #[target_feature(enable = "avx512f,avx512bw,avx512bf16")]
    #[inline]
    unsafe fn pack_b_tile(k: usize, n: usize, b: MatRef, j0: usize, k0: usize, dst: &mut [u16]) {
        let mut rows = [_mm512_setzero_si512(); 16];
        let nn = n.saturating_sub(j0).min(16);
        let kn = k.saturating_sub(k0);
        if b.cs == 1 {
            // Row-major B: interleave rows 2p and 2p+1.
            for (p, row) in rows.iter_mut().enumerate() {
                let (ka, kb) = (k0 + 2 * p, k0 + 2 * p + 1);
                // SAFETY: loads stay inside rows ka / kb's first n elements.
                unsafe {
                    let lo = if ka < k {
                        load(b.data, ka * b.rs + j0, nn)
                    } else {
                        _mm512_setzero_ps()
                    };
                    let hi = if kb < k {
                        load(b.data, kb * b.rs + j0, nn)
                    } else {
                        _mm512_setzero_ps()
                    };
                    *row = interleave(cvt(lo, hi));
                }
            }
        } else if b.rs == 1 {
            // Transposed B: column j's 32 k values are contiguous and already in pair order;
            // transpose 16 columns × 16 pairs to 16 pair rows × 16 columns.
            for (j, row) in rows.iter_mut().enumerate() {
                if j < nn {
                    let at = (j0 + j) * b.cs + k0;
                    // SAFETY: loads stay inside column j's first k elements.
                    unsafe {
                        *row = cvt(
                            load(b.data, at, kn.min(16)),
                            load(b.data, at + 16, kn.saturating_sub(16)),
                        );
                    }
                }
            }
            // SAFETY: plain register shuffles.
            unsafe { transpose16(&mut rows) };
        } else {
            for (p, row) in rows.iter_mut().enumerate() {
                let mut v = [0u16; 32];
                for (e, x) in v.iter_mut().enumerate() {
                    let (kx, j) = (k0 + 2 * p + e % 2, j0 + e / 2);
                    if kx < k && j < n {
                        *x = to_bf16(b.data[kx * b.rs + j * b.cs]);
                    }
                }
                // SAFETY: 64 bytes read from a 64-byte array.
                *row = unsafe { _mm512_loadu_si512(v.as_ptr().cast()) };
            }
        }
        // SAFETY: dst is one 512-element tile.
        unsafe { store_rows(&rows, dst) };
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn transpose16_transposes() {
            if !std::is_x86_feature_detected!("avx512f") {
                return;
            }
            let src: Vec<i32> = (0..256).collect();
            let mut r = [unsafe { _mm512_setzero_si512() }; 16];
            for (i, v) in r.iter_mut().enumerate() {
                *v = unsafe { _mm512_loadu_si512(src[16 * i..].as_ptr().cast()) };
            }
            unsafe { transpose16(&mut r) };
            for (i, v) in r.iter().enumerate() {
                let row: [i32; 16] = unsafe { std::mem::transmute(*v) };
                for (j, x) in row.iter().enumerate() {
                    assert_eq!(*x, (16 * j + i) as i32, "row {i} col {j}");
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

    #[test]
    fn bf16_products_match_rounded_inputs_for_every_layout_and_odd_shapes() {
        let mut seed = 7u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        let mut ws = Workspace::new(Precision::Bf16);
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
                gemm(m, n, k, am, bm, &mut c, true, epi, &mut ws);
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
