//! One module per group of subcommands; each turns parsed arguments into library calls.

pub mod baseline;
pub mod browser;
pub mod children;
pub mod env;
pub mod inspect;
pub mod sweep;
pub mod train;
