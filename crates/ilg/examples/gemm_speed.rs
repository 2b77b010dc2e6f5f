//! Micro-benchmark of the GEMM shapes of an MLP update (1 thread): prints GFLOP/s per shape.

use ilg::learn::gemm::{Epilogue, MatRef, Workspace, gemm};
use std::time::Instant;

fn main() {
    let mut ws = Workspace::default();
    for &(m, n, k, ta, tb, name) in &[
        (1024, 256, 256, false, false, "forward 1024x256x256"),
        (512, 256, 256, false, true, "backward dX 512x256x256 (B^T)"),
        (256, 256, 512, true, false, "backward dW 256x256x512 (A^T)"),
        (1024, 256, 6, false, false, "first layer 1024x256x6"),
    ] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let bias = vec![0.1f32; n];
        let mut c = vec![0.0f32; m * n];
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
        let reps = 200;
        let t = Instant::now();
        for _ in 0..reps {
            gemm(
                m,
                n,
                k,
                am,
                bm,
                &mut c,
                false,
                Epilogue::BiasRelu(&bias),
                &mut ws,
            );
        }
        let s = t.elapsed().as_secs_f64();
        let gflops = 2.0 * (m * n * k * reps) as f64 / s / 1e9;
        println!(
            "{name}: {gflops:.1} GFLOP/s ({:.1} us per call)",
            s / reps as f64 * 1e6
        );
    }
}
