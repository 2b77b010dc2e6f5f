//! GFLOP/s of the matrix products of a 256-unit RCE update (batch 256 / 512 / 768 rows, 256 ×
//! 256 weights) in each layout the MLP uses (forward A·B, dW = Aᵀ·B, dX = A·Bᵀ), f32 and bf16,
//! one thread. Used by `bench/update` to place the products against the AMX peak.
//! `gemm_speed [SECONDS]`.

use ilg::learn::bf16::{Precision, kernel_report};
use ilg::learn::gemm::{Epilogue, MatRef, Workspace, gemm};
use std::time::Instant;

fn main() {
    let secs: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.5);
    println!("# {}", kernel_report());
    for (m, n, k, layout) in [
        (512, 256, 256, "forward"),
        (256, 256, 512, "dW"),
        (512, 256, 256, "dX"),
    ] {
        let a = vec![0.01f32; m * k];
        let b = vec![0.02f32; k * n];
        let mut c = vec![0.0f32; m * n];
        let mut line = format!("{layout} {m}x{n}x{k}:");
        for p in [Precision::F32, Precision::Bf16] {
            let mut ws = Workspace::new(p);
            let (am, bm) = match layout {
                "forward" => (MatRef::rows(&a, k), MatRef::rows(&b, n)),
                "dW" => (MatRef::t(&a, m), MatRef::rows(&b, n)),
                _ => (MatRef::rows(&a, k), MatRef::t(&b, k)),
            };
            let t = Instant::now();
            let mut reps = 0u64;
            while t.elapsed().as_secs_f64() < secs {
                gemm(m, n, k, am, bm, &mut c, false, Epilogue::None, &mut ws);
                reps += 1;
            }
            let gflops = 2.0 * (m * n * k) as f64 * reps as f64 / t.elapsed().as_secs_f64() / 1e9;
            line += &format!(" {} {gflops:.0} GFLOP/s", p.name());
        }
        println!("{line}");
    }
}
