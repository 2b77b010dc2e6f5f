//! Times the matrix products of a U-Net convolution (development aid).
use ilg::learn::gemm::{Epilogue, MatRef, Workspace, gemm};
use std::time::Instant;
fn main() {
    let mut ws = Workspace::default();
    for &(m, n, k) in &[(256usize, 256usize, 1280usize), (1024, 64, 320)] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0.0f32; m * n];
        let time = |f: &mut dyn FnMut()| {
            let t = Instant::now();
            for _ in 0..10 { f(); }
            let s = t.elapsed().as_secs_f64() / 10.0;
            2.0 * (m * n * k) as f64 / s / 1e9
        };
        let nn = time(&mut || gemm(m, n, k, MatRef::rows(&a, k), MatRef::rows(&b, n), &mut c, false, Epilogue::None, &mut ws));
        let mut c2 = vec![0.0f32; k * n];
        let tn = time(&mut || gemm(k, n, m, MatRef::t(&a, k), MatRef::rows(&c, n), &mut c2, true, Epilogue::None, &mut ws));
        let mut c3 = vec![0.0f32; m * k];
        let nt = time(&mut || gemm(m, k, n, MatRef::rows(&c, n), MatRef::t(&b, n), &mut c3, false, Epilogue::None, &mut ws));
        println!("m {m} n {n} k {k}: NN {nn:.1} GFLOP/s, TN (dW) {tn:.1}, NT (dX) {nt:.1}");
    }
}
