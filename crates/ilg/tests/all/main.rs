//! The library's integration tests, compiled into one binary.

mod architecture;
mod baseline;
mod env_runner;
mod gym;
mod learn;
mod maze;
mod planner;
mod run;
mod spec_errors;
#[cfg(feature = "stack")]
mod stack;

/// The seed of a fuzz test: `ILG_FUZZ_SEED` if set, else a new one each run (so each run tries
/// new inputs; a failure prints the seed that reproduces it).
pub fn fuzz_seed() -> u64 {
    std::env::var("ILG_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64)
        })
}

/// The run.json settings of an HRM test run of `task` (seed `seed`, `eval_episodes` rollouts per
/// evaluation) with `hrm`.
pub fn hrm_info(
    task: &ilg::spec::Task,
    seed: u64,
    eval_episodes: usize,
    hrm: ilg::baseline::hrm::HrmConfig,
) -> ilg::baseline::HrmInfo {
    ilg::baseline::HrmInfo {
        header: ilg::run::RunHeader::now(seed, task, eval_episodes),
        hrm,
    }
}
