//! Learners: the GEMM and MLP they run on, Adam, the tanh-Gaussian actor, replay, SAC and RCE
//! updates (JaxRL split), RCE as the planner's edge learner, checkpoints (`docs/learners.md`);
//! Diffusion Policy's 1-D convolutions, U-Net and noise schedule (`docs/baselines.md`).

pub mod actor;
pub mod adam;
pub mod agent;
pub mod bf16;
pub mod checkpoint;
pub mod config;
pub mod conv;
pub mod ddpg;
pub mod ddpm;
pub mod denormal;
pub mod edge;
pub mod gemm;
pub mod mlp;
pub mod replay;
pub mod sac;
pub mod unet;
pub mod vmath;
