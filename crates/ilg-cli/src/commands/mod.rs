//! One module per group of subcommands; each turns parsed arguments into library calls.

pub mod baseline;
pub mod browser;
pub mod children;
pub mod env;
pub mod inspect;
pub mod sweep;
pub mod train;

/// "95% interval lo–hi": the Wilson interval that `n` rollouts at success rate `rate` leave for
/// the policy's true rate, as every summary and `ilg eval` print it.
pub(crate) fn interval95(rate: f64, n: usize) -> String {
    let (lo, hi) = ilg::run::eval::wilson95(rate, n);
    format!("95% interval {lo:.3}–{hi:.3}")
}
