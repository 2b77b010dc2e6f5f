//! Landmarks as regions of observations ([`Region`]), the simulated teacher of `box` landmarks
//! ([`BoxTeacher`]) and the teacher of a run, whichever kind ([`AnyTeacher`]).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::maze::{MazeTeacher, judge, request_seed};
use super::{Rollout, Teacher, TeacherError, Verdict};
use crate::env::Env;
use crate::env::any::AnyEnv;
use crate::env::cubes::{GraspRule, Truth};
use crate::env::maze::Disk;
use crate::graph::{Landmark, VertexId};

/// A landmark as a set of observations.
#[derive(Debug, Clone, PartialEq)]
pub enum Region {
    /// A maze disk around a position (obs[0], obs[1]).
    Disk(Disk),
    /// A box in observation space.
    Box {
        /// Lower bounds.
        low: Vec<f64>,
        /// Upper bounds.
        high: Vec<f64>,
    },
    /// Cube `cube` (0 = A, 1 = B) lifted, read by the rule (Stack, on the true state).
    Grasp {
        /// The cube.
        cube: usize,
        /// How "lifted" is read.
        rule: GraspRule,
    },
    /// One cube stacked on the other: `top` Some(c) for cube c on top, None for either
    /// (Stack, on the true state).
    Stacked {
        /// The cube on top, or None for either.
        top: Option<usize>,
    },
}

impl Region {
    /// Is the step with observation `obs` and true state `truth` in the region? (Stack
    /// regions read the true state, the others the observation.)
    pub fn contains(&self, obs: &[f64], truth: &[f64]) -> bool {
        match self {
            Region::Disk(d) => d.contains(obs),
            Region::Box { low, high } => Landmark::box_contains(low, high, obs),
            Region::Grasp { cube, rule } => {
                truth.len() == Truth::DIM && Truth::read(truth).lifted(*cube, *rule)
            }
            Region::Stacked { top } => {
                truth.len() == Truth::DIM && {
                    let t = Truth::read(truth);
                    match top {
                        Some(c) => t.stacked(*c),
                        None => t.stacked(0) || t.stacked(1),
                    }
                }
            }
        }
    }
}

/// The simulated teacher of `box` landmarks: illustrations are observations the env really
/// produced (with an env to explore, as every run gives it), else points drawn uniformly in the
/// box; the same request gets the same answer; success when the last observation is in the box.
#[derive(Clone)]
pub struct BoxTeacher {
    names: Vec<String>,
    regions: Vec<Option<Region>>,
    seed: u64,
    explore: Option<Explorer>,
    /// A user's own illustrations per vertex (`illustrations = "FILE"`), used instead of
    /// exploring.
    given: Vec<Option<Vec<Vec<f64>>>>,
}

impl std::fmt::Debug for BoxTeacher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BoxTeacher")
            .field("names", &self.names)
            .field("regions", &self.regions)
            .field("seed", &self.seed)
            .field("explores", &self.explore.is_some())
            .field(
                "given",
                &self
                    .given
                    .iter()
                    .map(|g| g.as_ref().map(Vec::len))
                    .collect::<Vec<_>>(),
            )
            .finish()
    }
}

/// Env steps of random-action exploration one illustration request may spend.
pub const EXPLORE_BUDGET: u64 = crate::env::config::GymTaskSpec::DEFAULT_EXPLORE_STEPS;

/// Where a box teacher finds real observations: rollouts of uniformly random actions in
/// [−1, 1] from the env's own resets, each as long as the whole route.
#[derive(Clone)]
struct Explorer {
    env: AnyEnv,
    horizon: usize,
    budget: u64,
}

impl Explorer {
    /// Up to `want` observations inside `v`'s region, one from each rollout that reached it
    /// after first entering the landmarks of `path` after its source in order (a step chosen
    /// uniformly among that rollout's steps inside, so that illustrations spread over many
    /// rollouts rather than crowd one); and the env steps spent.
    fn collect(
        &mut self,
        regions: &[Option<Region>],
        v: VertexId,
        path: &[VertexId],
        want: usize,
        rng: &mut ChaCha8Rng,
    ) -> (Vec<Vec<f64>>, u64) {
        let (od, ad) = (self.env.obs_dim(), self.env.act_dim());
        let (mut obs, mut act) = (vec![0.0; od], vec![0.0; ad]);
        let inside =
            |u: VertexId, o: &[f64]| regions[u].as_ref().is_some_and(|r| r.contains(o, &[]));
        let (mut found, mut steps) = (Vec::new(), 0u64);
        while steps < self.budget && found.len() < want {
            self.env.reset(rng.random(), &mut obs);
            let mut passed = 1.min(path.len());
            // Reservoir sampling of one step among this rollout's steps inside.
            let (mut pick, mut seen): (Option<Vec<f64>>, u64) = (None, 0);
            for t in 0..=self.horizon {
                if t > 0 {
                    if steps >= self.budget {
                        break;
                    }
                    for a in act.iter_mut() {
                        *a = rng.random_range(-1.0..=1.0);
                    }
                    let out = self.env.step(&act, &mut obs);
                    steps += 1;
                    if out.terminated || out.truncated {
                        break;
                    }
                }
                while passed < path.len() && inside(path[passed], &obs) {
                    passed += 1;
                }
                if passed == path.len() && inside(v, &obs) {
                    seen += 1;
                    if rng.random_range(0..seen) == 0 {
                        pick = Some(obs.clone());
                    }
                }
            }
            found.extend(pick);
        }
        (found, steps)
    }
}

impl BoxTeacher {
    /// A teacher of the vertices `names`, whose landmarks are `regions` (boxes), drawing
    /// illustrations from `seed`.
    pub fn new(names: Vec<String>, regions: Vec<Option<Region>>, seed: u64) -> Self {
        let given = vec![None; names.len()];
        BoxTeacher {
            names,
            regions,
            seed,
            explore: None,
            given,
        }
    }

    /// The same teacher illustrating vertex `v` with `observations` (a user's own, checked by
    /// the caller): each request gets `count` of them, drawn without replacement by the
    /// request's seed.
    pub fn with_given(mut self, v: VertexId, observations: Vec<Vec<f64>>) -> Self {
        self.given[v] = Some(observations);
        self
    }

    /// How many observations vertex `v`'s own illustrations file gave (`None`: it has none).
    pub fn given_count(&self, v: VertexId) -> Option<usize> {
        self.given.get(v)?.as_ref().map(Vec::len)
    }

    /// The same teacher illustrating with real observations of `env`, found by rollouts of
    /// random actions `horizon` steps long (at most [`EXPLORE_BUDGET`] env steps a request).
    pub fn exploring(mut self, env: AnyEnv, horizon: usize) -> Self {
        self.explore = Some(Explorer {
            env,
            horizon,
            budget: EXPLORE_BUDGET,
        });
        self
    }

    /// Caps exploration at `steps` env steps per request (default [`EXPLORE_BUDGET`]).
    pub fn explore_budget(mut self, steps: u64) -> Self {
        if let Some(x) = &mut self.explore {
            x.budget = steps;
        }
        self
    }

    fn region(&self, v: VertexId) -> Result<&Region, TeacherError> {
        region_of(&self.names, &self.regions, v)
    }
}

/// Vertex `v`'s region, or the teacher's error naming the vertex that has none.
pub(crate) fn region_of<'a>(
    names: &[String],
    regions: &'a [Option<Region>],
    v: VertexId,
) -> Result<&'a Region, TeacherError> {
    regions[v].as_ref().ok_or_else(|| TeacherError::Unknown {
        vertex: names[v].clone(),
        reason: "it has no landmark in the task file".into(),
    })
}

impl Teacher for BoxTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        let Region::Box { low, high } = region_of(&self.names, &self.regions, v)? else {
            return Err(TeacherError::Unknown {
                vertex: self.names[v].clone(),
                reason: "a box teacher illustrates only box landmarks".into(),
            });
        };
        let mut rng = ChaCha8Rng::seed_from_u64(request_seed(self.seed, v, path));
        if let Some(given) = &self.given[v] {
            if given.len() < count {
                return Err(TeacherError::Unknown {
                    vertex: self.names[v].clone(),
                    reason: format!(
                        "{count} illustrations asked for; its illustrations file has {}",
                        given.len()
                    ),
                });
            }
            let mut order: Vec<usize> = (0..given.len()).collect();
            draw_without_replacement(&mut order, count, &mut rng);
            return Ok(order.iter().map(|&i| given[i].clone()).collect());
        }
        if let Some(x) = &mut self.explore {
            // Twice as many rollouts as asked, so that even the choice among them is random.
            let want = count.saturating_mul(2);
            let (mut found, steps) = x.collect(&self.regions, v, path, want, &mut rng);
            if found.len() < count {
                let route: Vec<&str> = path.iter().map(|&u| self.names[u].as_str()).collect();
                return Err(TeacherError::Unknown {
                    vertex: self.names[v].clone(),
                    reason: format!(
                        "{} env steps of random actions (after passing {}) found {} of the {count} \
                         observations asked for inside its box; widen the box, give a landmark \
                         that random exploration reaches, an `illustrations` or `illustration_states` \
                         file, or raise [env.gymnasium] explore_steps",
                        steps,
                        route.join(" → "),
                        found.len()
                    ),
                });
            }
            draw_without_replacement(&mut found, count, &mut rng);
            return Ok(found);
        }
        if low.iter().chain(high).any(|b| !b.is_finite()) {
            return Err(TeacherError::Unknown {
                vertex: self.names[v].clone(),
                reason: "its box has an infinite bound, so it cannot be illustrated by points \
                         drawn in it; give the teacher an env to explore"
                    .into(),
            });
        }
        Ok((0..count)
            .map(|_| {
                low.iter()
                    .zip(high)
                    .map(|(&l, &h)| if l < h { rng.random_range(l..=h) } else { l })
                    .collect()
            })
            .collect())
    }

    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        let r = self.region(v)?;
        Ok(judge(rollout, |o, t| r.contains(o, t)))
    }
}

/// Keeps `count` of `items` (≤ its length), drawn uniformly without replacement (a partial
/// Fisher-Yates shuffle), in the order drawn.
fn draw_without_replacement<T>(items: &mut Vec<T>, count: usize, rng: &mut ChaCha8Rng) {
    for i in 0..count {
        let j = rng.random_range(i..items.len());
        items.swap(i, j);
    }
    items.truncate(count);
}

/// The teacher of a run.
pub enum AnyTeacher {
    /// Maze disks.
    Maze(MazeTeacher),
    /// Observation boxes.
    Box(BoxTeacher),
    /// The Stack family's demonstrator and true state.
    #[cfg(feature = "stack")]
    Stack(Box<super::stack::StackTeacher>),
    /// A person or script through the JSON API, or a replay of recorded answers.
    Remote(Box<super::remote::RemoteTeacher>),
}

impl Teacher for AnyTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        match self {
            AnyTeacher::Maze(t) => t.request_illustration(v, path, count),
            AnyTeacher::Box(t) => t.request_illustration(v, path, count),
            #[cfg(feature = "stack")]
            AnyTeacher::Stack(t) => t.request_illustration(v, path, count),
            AnyTeacher::Remote(t) => t.request_illustration(v, path, count),
        }
    }
    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        match self {
            AnyTeacher::Maze(t) => t.query_success(v, rollout),
            AnyTeacher::Box(t) => t.query_success(v, rollout),
            #[cfg(feature = "stack")]
            AnyTeacher::Stack(t) => t.query_success(v, rollout),
            AnyTeacher::Remote(t) => t.query_success(v, rollout),
        }
    }
}
