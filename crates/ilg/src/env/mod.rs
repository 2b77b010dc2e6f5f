//! Environments with Gymnasium semantics: the point maze (in Rust), Pendulum-v1 (in Rust, for
//! SAC's check), any Gymnasium env through the Python bridge, their settings ([`config`]) and
//! the env of a run ([`any::AnyEnv`]). The planner and learners use only [`Env`]; an env knows
//! nothing of landmarks or graphs (teachers judge those).

pub mod any;
pub mod config;
pub mod cubes;
pub mod gym;
pub mod maze;
pub mod pendulum;
#[cfg(feature = "stack")]
pub mod stack;

/// A file's bytes, gunzipped if it starts with gzip's magic bytes (recordings may be either).
pub fn read_maybe_gzip(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let bytes = std::fs::read(path)?;
    if !bytes.starts_with(&[0x1f, 0x8b]) {
        return Ok(bytes);
    }
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(&bytes[..]).read_to_end(&mut out)?;
    Ok(out)
}

/// An env that can no longer answer: the Gymnasium bridge's Python died, was stopped past its
/// timeout, or answered nonsense. [`Env`]'s methods are infallible (they run in the hot loops),
/// so such an env raises this as a panic payload ([`EnvFault::raise`]); a caller turns it back
/// into an error with [`catch_env_fault`], and [`quiet_env_faults`] keeps the panic hook from
/// printing it as a crash. Nothing of a run's directory is half-written when it unwinds
/// (checkpoints are written whole and renamed), so the run resumes from its last checkpoint.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct EnvFault(pub String);

impl EnvFault {
    /// Unwinds with this fault as the payload.
    pub fn raise(message: String) -> ! {
        std::panic::panic_any(EnvFault(message))
    }
}

/// Runs `f`; an [`EnvFault`] raised inside it (on this thread or a rayon worker it waits on)
/// comes back as `Err`, any other panic goes on unwinding.
pub fn catch_env_fault<T>(f: impl FnOnce() -> T) -> Result<T, EnvFault> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|payload| {
        match payload.downcast::<EnvFault>() {
            Ok(fault) => *fault,
            Err(other) => std::panic::resume_unwind(other),
        }
    })
}

/// Installs a panic hook that stays silent for an [`EnvFault`] (it is reported as an error by
/// whoever catches it) and prints every other panic as the previous hook did.
pub fn quiet_env_faults() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if info.payload().downcast_ref::<EnvFault>().is_none() {
            previous(info);
        }
    }));
}

/// What a step reports besides the observation (Gymnasium's reward, `terminated`,
/// `truncated`). ILG tasks have no reward (0); it serves the SAC validation envs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outcome {
    /// The env's own reward, if it has one.
    pub reward: f64,
    /// The episode reached a terminal state of the MDP.
    pub terminated: bool,
    /// The episode was cut by a time limit or similar.
    pub truncated: bool,
}

/// A reinforcement-learning environment. Observations and actions are f64 slices written into
/// caller-owned buffers, so stepping allocates nothing.
pub trait Env {
    /// Length of an observation.
    fn obs_dim(&self) -> usize;
    /// Length of an action.
    fn act_dim(&self) -> usize;
    /// Starts an episode from the reset distribution, drawn with `seed`; writes the observation.
    fn reset(&mut self, seed: u64, obs: &mut [f64]);
    /// Applies `action` (clipped by the env to its bounds); writes the next observation.
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome;
    /// Length of the true state a simulated teacher judges landmarks on, beyond the
    /// observation (0: it judges observations). The learner never sees it.
    fn truth_dim(&self) -> usize {
        0
    }
    /// Writes that true state (`truth_dim` values) as of the last observation.
    fn truth(&self, _out: &mut [f64]) {}
}

/// N copies of an env stepped together, observations and actions laid out row after row, so a
/// policy can act on the whole batch at once.
#[derive(Debug, Clone)]
pub struct VecEnv<E> {
    /// The environments.
    pub envs: Vec<E>,
}

impl<E: Env> VecEnv<E> {
    /// A batch of `envs` (at least one, all of the same dimensions).
    pub fn new(envs: Vec<E>) -> Self {
        assert!(!envs.is_empty(), "a VecEnv needs at least one env");
        VecEnv { envs }
    }
    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    /// Always false: a VecEnv holds at least one env.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Observation length of one env.
    pub fn obs_dim(&self) -> usize {
        self.envs[0].obs_dim()
    }
    /// Action length of one env.
    pub fn act_dim(&self) -> usize {
        self.envs[0].act_dim()
    }
    /// Keeps env k only if `keep[k]` (in order); at least one must be kept.
    pub fn retain(&mut self, keep: &[bool]) {
        assert!(keep.iter().any(|&k| k), "a VecEnv needs at least one env");
        let mut k = 0;
        self.envs.retain(|_| {
            k += 1;
            keep.get(k - 1).copied().unwrap_or(false)
        });
    }
    /// Resets env k with `seeds[k]`; observations into `obs` (len × obs_dim).
    pub fn reset(&mut self, seeds: &[u64], obs: &mut [f64]) {
        let od = self.obs_dim();
        for ((e, &s), o) in self
            .envs
            .iter_mut()
            .zip(seeds)
            .zip(obs.chunks_exact_mut(od))
        {
            e.reset(s, o);
        }
    }
    /// The true states of all envs, row after row (len × truth_dim).
    pub fn truth(&self, out: &mut [f64]) {
        let td = self.envs[0].truth_dim();
        if td == 0 {
            return;
        }
        for (e, o) in self.envs.iter().zip(out.chunks_exact_mut(td)) {
            e.truth(o);
        }
    }
    /// Steps env k with action row k; observations into `obs`, outcomes into `out`.
    pub fn step(&mut self, actions: &[f64], obs: &mut [f64], out: &mut [Outcome]) {
        let (od, ad) = (self.obs_dim(), self.act_dim());
        for (((e, a), o), r) in self
            .envs
            .iter_mut()
            .zip(actions.chunks_exact(ad))
            .zip(obs.chunks_exact_mut(od))
            .zip(out.iter_mut())
        {
            *r = e.step(a, o);
        }
    }
}
