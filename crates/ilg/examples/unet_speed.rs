//! Times one forward and backward pass of Diffusion Policy's U-Net (development aid).
use ilg::learn::bf16::Precision;
use ilg::learn::gemm::Workspace;
use ilg::learn::unet::{Unet, UnetCache, UnetShape};
use rand::SeedableRng;
use std::time::Instant;

fn main() {
    let dims: Vec<usize> = std::env::args()
        .nth(1)
        .unwrap_or("64,128,256".into())
        .split(',')
        .map(|s| s.parse().unwrap())
        .collect();
    let prec = if std::env::args().nth(2).as_deref() == Some("bf16") {
        Precision::Bf16
    } else {
        Precision::F32
    };
    let shape = UnetShape {
        act_dim: 2,
        cond_dim: 8,
        step_embed: dims[0],
        down_dims: dims,
        kernel: 5,
        groups: 8,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let net = Unet::new(&shape, &mut rng);
    let (b, h) = (128, 8);
    let x = vec![0.1f32; b * h * 2];
    let k: Vec<f32> = (0..b).map(|i| (i % 100) as f32).collect();
    let cond = vec![0.2f32; b * 8];
    let mut ws = Workspace::new(prec);
    let mut c = UnetCache::default();
    let mut g = vec![0.0; net.params.len()];
    for rep in 0..3 {
        let t0 = Instant::now();
        net.forward(&x, &k, &cond, b, h, &mut c, &mut ws);
        let t1 = Instant::now();
        let dy = c.output().to_vec();
        net.backward(&mut c, &dy, &mut g, &mut ws);
        let t2 = Instant::now();
        let macs = net.macs_per_sample(h) as f64 * b as f64;
        println!(
            "rep {rep}: params {} forward {:.1} ms ({:.1} GFLOP/s) backward {:.1} ms",
            net.params.len(),
            (t1 - t0).as_secs_f64() * 1e3,
            2.0 * macs / (t1 - t0).as_secs_f64() / 1e9,
            (t2 - t1).as_secs_f64() * 1e3
        );
    }
}
