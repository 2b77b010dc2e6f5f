//! The real interval runner: request illustrations, train the edge learner from the start
//! states that the frozen prefix policy reaches, sequence, estimate with teacher queries
//! (Algorithm 1, lines 9–12; `planner.md` §2, §4, §5).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{
    Budget, Estimation, IntervalResult, IntervalRunner, PathPolicy, PlanError, PlannerConfig,
    PlannerState, Policy, Sprt, StepKind, path_vertices,
};
use crate::env::{Env, Outcome, VecEnv};
use crate::graph::{EdgeId, Ilg};
use crate::teacher::region::Region;
use crate::teacher::{Rollout, Teacher, TeacherLog};

/// Why an edge learner failed.
#[derive(Debug, thiserror::Error)]
pub enum LearnError {
    /// Training diverged (a NaN or infinity in a loss or a weight).
    #[error("training diverged: {0}")]
    Diverged(String),
    /// Anything else the learner reports.
    #[error("{0}")]
    Other(String),
}

/// Learns edge policies. Each edge keeps its own learner state (networks, optimiser, replay
/// buffer) across all the intervals dovetailed onto it (`planner.md` §2).
pub trait EdgeLearner<E: Env> {
    /// The frozen, deterministic edge policy this learner hands out.
    type Policy: Policy + Clone;

    /// Trains `edge` for one interval: call `job.start_episode()` for each training episode
    /// and `job.step()` for each action, until either returns `None`.
    fn train_interval(
        &mut self,
        edge: EdgeId,
        job: &mut IntervalJob<'_, E, Self::Policy>,
    ) -> Result<(), LearnError>;

    /// A frozen snapshot of `edge`'s current deterministic policy.
    fn policy(&self, edge: EdgeId) -> Self::Policy;
}

/// One learning interval as the learner sees it: start states behind the frozen prefix, a
/// step function that counts edge steps against intervalLength and the global budget.
pub struct IntervalJob<'a, E: Env, P: Policy> {
    env: &'a mut E,
    prefix: &'a PathPolicy<P>,
    illustrations: &'a [Vec<f64>],
    episode_length: usize,
    left: u64,
    budget: &'a mut Budget,
    rng: &'a mut ChaCha8Rng,
    obs: Vec<f64>,
    act: Vec<f64>,
    t: usize,
    over: bool,
    progress: Option<ProgressRef<'a>>,
    edge: EdgeId,
    reach: EpisodeReach<'a>,
}

/// Counts the training episodes whose edge segment reached the edge's target landmark, as the
/// task's landmark rule judges it (a diagnostic beside the learner: it asks no teacher query
/// and the learner never sees it).
struct EpisodeReach<'a> {
    landmark: Option<&'a Region>,
    truth: Vec<f64>,
    episodes: u64,
    reached: u64,
    hit: bool,
}

impl EpisodeReach<'_> {
    /// Closes the episode that has taken `steps` edge steps (none: nothing to count).
    fn close(&mut self, steps: usize) {
        if steps > 0 {
            self.episodes += 1;
            self.reached += u64::from(self.hit);
        }
        self.hit = false;
    }

    /// The fraction of counted episodes that reached the landmark.
    fn fraction(&self) -> Option<f64> {
        (self.landmark.is_some() && self.episodes > 0)
            .then(|| self.reached as f64 / self.episodes as f64)
    }
}

type ProgressRef<'a> = &'a mut dyn FnMut(EdgeId, u64, &Budget);

/// A progress report: the edge being trained, edge steps left in its interval, the budget.
pub type ProgressFn = Box<dyn FnMut(EdgeId, u64, &Budget)>;

/// Edge steps between two progress reports.
const PROGRESS_EVERY: u64 = 1000;

impl<E: Env, P: Policy> IntervalJob<'_, E, P> {
    /// The landmark's illustrations: the learner's success examples.
    pub fn illustrations(&self) -> &[Vec<f64>] {
        self.illustrations
    }
    /// Edge steps per training episode.
    pub fn episode_length(&self) -> usize {
        self.episode_length
    }
    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.env.act_dim()
    }
    /// Edge steps left in this interval (the budget may end it sooner).
    pub fn steps_left(&self) -> u64 {
        if self.over {
            0
        } else {
            self.left.min(self.budget.remaining())
        }
    }

    /// Starts a training episode: reset, then the frozen prefix for its horizon. Returns the
    /// edge segment's first observation, or `None` once the interval or the budget is over.
    pub fn start_episode(&mut self) -> Option<&[f64]> {
        // The previous episode ends here (counted once: t is 0 until the next edge step).
        self.reach.close(self.t);
        self.t = 0;
        if self.steps_left() == 0 {
            return None;
        }
        let seed = self.rng.next_u64();
        self.env.reset(seed, &mut self.obs);
        for t in 0..self.prefix.horizon() {
            if self.budget.take(StepKind::Prefix, 1) == 0 {
                self.over = true;
                return None;
            }
            self.prefix.act(t, &self.obs, &mut self.act);
            let out = self.env.step(&self.act, &mut self.obs);
            if out.terminated {
                break;
            }
        }
        if self.budget.remaining() == 0 {
            self.over = true;
            return None;
        }
        Some(&self.obs)
    }

    /// Takes one edge step. Returns the next observation and the outcome, with `truncated` set
    /// at the end of the episode's episode_length steps; `None` if no step could be taken.
    pub fn step(&mut self, action: &[f64]) -> Option<(&[f64], Outcome)> {
        if self.steps_left() == 0 {
            self.over = true;
            return None;
        }
        self.budget.take(StepKind::Edge, 1);
        self.left -= 1;
        if self.left.is_multiple_of(PROGRESS_EVERY)
            && let Some(report) = self.progress.as_mut()
        {
            report(self.edge, self.left, self.budget);
        }
        let mut out = self.env.step(action, &mut self.obs);
        self.t += 1;
        if let Some(landmark) = self.reach.landmark
            && !self.reach.hit
        {
            self.env.truth(&mut self.reach.truth);
            self.reach.hit = landmark.contains(&self.obs, &self.reach.truth);
        }
        out.truncated |= self.t >= self.episode_length;
        Some((&self.obs, out))
    }
}

/// Runs intervals in a real environment with a real (or simulated) teacher.
pub struct EnvRunner<E: Env, L: EdgeLearner<E>, T: Teacher> {
    /// The environment.
    pub env: E,
    /// The edge learner.
    pub learner: L,
    /// The teacher, counted.
    pub teacher: TeacherLog<T>,
    /// policy[v]: the adopted path policy of every vertex reached so far.
    pub policies: Vec<Option<PathPolicy<L::Policy>>>,
    rng: ChaCha8Rng,
    pending: Option<(EdgeId, L::Policy)>,
    /// Called every 1000 edge steps with the edge, its interval's edge steps left, the budget.
    pub progress: Option<ProgressFn>,
    /// Each vertex's landmark as the task's rule defines it, for the diagnostic of
    /// [`last_reached`](Self::last_reached) (empty: no diagnostic).
    pub landmarks: Vec<Option<Region>>,
    last_reached: Option<f64>,
}

impl<E: Env + Clone, L: EdgeLearner<E>, T: Teacher> EnvRunner<E, L, T> {
    /// The stream that draws reset seeds (part of a checkpoint).
    pub fn rng(&self) -> &ChaCha8Rng {
        &self.rng
    }

    /// The fraction of the last interval's training episodes whose edge segment reached the
    /// edge's target landmark at some step after its first action, judged by
    /// [`landmarks`](Self::landmarks) (`None` without a rule for that landmark or without
    /// episodes). The learner explores with its stochastic policy, so this is how often
    /// exploration gets there, not what the teacher's queries of the deterministic policy see.
    pub fn last_reached(&self) -> Option<f64> {
        self.last_reached
    }

    /// Rebuilds a runner from checkpointed parts.
    pub fn restore(
        env: E,
        learner: L,
        teacher: TeacherLog<T>,
        policies: Vec<Option<PathPolicy<L::Policy>>>,
        rng: ChaCha8Rng,
    ) -> Self {
        EnvRunner {
            env,
            learner,
            teacher,
            policies,
            rng,
            pending: None,
            progress: None,
            landmarks: Vec::new(),
            last_reached: None,
        }
    }

    /// A runner whose reset seeds come from `seed`.
    pub fn new(ilg: &Ilg, env: E, learner: L, teacher: T, seed: u64) -> Self {
        let mut policies = vec![None; ilg.len()];
        policies[ilg.source] = Some(PathPolicy::default());
        EnvRunner {
            env,
            learner,
            teacher: TeacherLog::new(teacher),
            policies,
            rng: ChaCha8Rng::seed_from_u64(seed),
            pending: None,
            progress: None,
            landmarks: Vec::new(),
            last_reached: None,
        }
    }

    /// estimateProbability: `queries` rollouts of `prefix` then `edge_policy` for
    /// `episode_length` steps from reset, one success query at the last step of each. Returns
    /// the success fraction and the latest successful entry step (counted from the start of
    /// the edge segment).
    fn estimate(
        &mut self,
        cfg: &PlannerConfig,
        v: usize,
        prefix: &PathPolicy<L::Policy>,
        edge_policy: &L::Policy,
        budget: &mut Budget,
    ) -> Result<(f64, Option<usize>), PlanError> {
        // All rollouts run in lockstep on copies of the env, so the policy acts on one batch
        // per step; the reset seeds are drawn in rollout order, as one after another would.
        let (od, ad, n) = (
            self.env.obs_dim(),
            self.env.act_dim(),
            cfg.estimation_queries,
        );
        let mut envs = VecEnv::new(vec![self.env.clone(); n]);
        let seeds: Vec<u64> = (0..n).map(|_| self.rng.next_u64()).collect();
        let mut obs = vec![0.0; n * od];
        let mut act = vec![0.0; n * ad];
        let mut out = vec![Outcome::default(); n];
        envs.reset(&seeds, &mut obs);
        let h = prefix.horizon();
        budget.take(StepKind::Estimation, (n * (h + cfg.episode_length)) as u64);
        for t in 0..h {
            prefix.act_batch(t, &obs, n, &mut act);
            envs.step(&act, &mut obs, &mut out);
        }
        let td = self.env.truth_dim();
        let mut truth = vec![0.0; n * td];
        let mut rollouts: Vec<Rollout> = (0..n).map(|_| Rollout::with_truth(od, td)).collect();
        let record = |rollouts: &mut [Rollout], obs: &[f64], truth: &[f64]| {
            for (k, (r, o)) in rollouts.iter_mut().zip(obs.chunks_exact(od)).enumerate() {
                r.push_with(o, &truth[k * td..(k + 1) * td]);
            }
        };
        envs.truth(&mut truth);
        record(&mut rollouts, &obs, &truth);
        for _ in 0..cfg.episode_length {
            edge_policy.act_batch(&obs, n, &mut act);
            envs.step(&act, &mut obs, &mut out);
            envs.truth(&mut truth);
            record(&mut rollouts, &obs, &truth);
        }
        // The questions: all of them (fixed), or one at a time until the sequential test
        // decides; the estimate is the success fraction of the rollouts asked about.
        let sprt = (cfg.estimation == Estimation::Sequential).then(|| Sprt::new(cfg));
        let (mut successes, mut asked) = (0, 0);
        let mut latest: Option<usize> = None;
        for rollout in &rollouts {
            let verdict = self.teacher.query_success(v, rollout)?;
            asked += 1;
            if verdict.success {
                successes += 1;
                latest = latest.max(verdict.entry_step);
            }
            if sprt.is_some_and(|t| t.decided(successes, asked)) {
                break;
            }
        }
        Ok((successes as f64 / asked as f64, latest))
    }
}

impl<E: Env + Clone, L: EdgeLearner<E>, T: Teacher> IntervalRunner for EnvRunner<E, L, T> {
    fn run_interval(
        &mut self,
        ilg: &Ilg,
        cfg: &PlannerConfig,
        state: &PlannerState,
        edge: EdgeId,
        budget: &mut Budget,
    ) -> Result<IntervalResult, PlanError> {
        let e = ilg.edges[edge];
        let before = budget.used;
        let prefix = self.policies[e.from].clone().expect(
            "invariant: edges are only selected out of explored vertices, which have a policy",
        );
        let path = state.path[e.from]
            .as_deref()
            .expect("invariant: explored vertices have a path");
        let illustrations = self.teacher.request_illustration(
            e.to,
            &path_vertices(ilg, path),
            cfg.illustration_count,
        )?;
        let (od, ad, td) = (self.env.obs_dim(), self.env.act_dim(), self.env.truth_dim());
        let mut job = IntervalJob {
            env: &mut self.env,
            prefix: &prefix,
            illustrations: &illustrations,
            episode_length: cfg.episode_length,
            left: cfg.interval_length,
            budget,
            rng: &mut self.rng,
            obs: vec![0.0; od],
            act: vec![0.0; ad],
            t: 0,
            over: false,
            progress: self.progress.as_deref_mut().map(|p| p as ProgressRef<'_>),
            edge,
            reach: EpisodeReach {
                landmark: self.landmarks.get(e.to).and_then(Option::as_ref),
                truth: vec![0.0; td],
                episodes: 0,
                reached: 0,
                hit: false,
            },
        };
        self.learner
            .train_interval(edge, &mut job)
            .map_err(|source| PlanError::Learn {
                edge: ilg.edge_label(edge),
                source,
            })?;
        job.reach.close(job.t);
        self.last_reached = job.reach.fraction();
        // Cut short by the budget (a learner may also end an interval early on its own).
        let cut = job.left > 0 && job.budget.remaining() == 0;
        let snapshot = self.learner.policy(edge);
        // Estimate only if the interval ran in full and every rollout fits the budget: queries
        // are the teacher's time, and a partial estimate is not an estimate. Without
        // estimation (`none`) the snapshot is adopted with horizon episode_length.
        let cost = cfg.estimation_queries as u64 * (prefix.horizon() + cfg.episode_length) as u64;
        let (estimate, latest) = if cfg.estimation.asks() && !cut && budget.remaining() >= cost {
            let (p, latest) = self.estimate(cfg, e.to, &prefix, &snapshot, budget)?;
            (Some(p), latest)
        } else {
            (None, None)
        };
        // App. D.1: the edge's horizon is the latest successful entry step + slack.
        let horizon = latest.map_or(cfg.episode_length, |t| t + cfg.horizon_slack);
        self.pending = Some((edge, snapshot));
        Ok(IntervalResult {
            estimate,
            horizon,
            steps: budget.used.since(&before),
        })
    }

    fn adopt(&mut self, ilg: &Ilg, edge: EdgeId, horizon: usize) {
        let e = ilg.edges[edge];
        let (pending_edge, snapshot) = self
            .pending
            .take()
            .expect("invariant: adopt follows run_interval");
        debug_assert_eq!(pending_edge, edge);
        let prefix = self.policies[e.from]
            .as_ref()
            .expect("invariant: the edge's source has a policy");
        self.policies[e.to] = Some(prefix.then(snapshot, horizon));
    }
}
