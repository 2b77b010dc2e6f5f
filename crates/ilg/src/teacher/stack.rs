//! The simulated Stack teacher (`stack.md` §5–6): landmarks judged on the simulator's true
//! state ([`Truth`]), illustrations drawn from the scripted, noisy pick-and-place demonstrator.
//!
//! An illustration of a grasp landmark is the observation at the first step the demonstrator
//! has lifted the cube's bottom ≥ 0.021 m off the table (~2 cm: with either reading of the
//! rule, a held and lifted cube); of a stack landmark, the first step the cubes are stacked
//! in the order the path asks (StackChoice's `stack` after `grasp A` is A on B) with the
//! gripper open, its fingers [`RELEASED_GAP`] apart: a released tower, not the instant the
//! finger pads part (at the first stacked step the fingers are 4–6 cm apart around the 4 cm
//! cube, the eef at its centre, a state hard to tell from the cube still held). Each comes
//! from its own demonstration, reset from its own seed; a demonstration that never gets there
//! in [`DEMO_STEPS`] steps is skipped.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::maze::{judge_entered, request_seed};
use super::region::{Region, region_of};
use super::{Rollout, Teacher, TeacherError, Verdict};
use crate::env::Env;
use crate::env::cubes::{GraspRule, Truth, finger_gap};
use crate::env::stack::StackEnv;
use crate::env::stack::demo::{self, noisy};
use crate::graph::VertexId;

/// Steps a demonstration gets (the paper's demonstrations are done by ~150).
pub const DEMO_STEPS: usize = 200;
/// The demonstrator's action noise (uniform ±, on the arm components).
pub const DEMO_NOISE: f64 = 0.1;
/// The finger gap (metres; 0.08 wide open, 0.04 around a cube) from which a stacked
/// demonstration's gripper counts as open, for a stack illustration.
pub const RELEASED_GAP: f64 = 0.07;
/// Demonstrations tried per illustration asked before the teacher gives up.
const TRIES_PER_ILLUSTRATION: usize = 10;

/// The simulated teacher of a Stack task.
pub struct StackTeacher {
    names: Vec<String>,
    regions: Vec<Option<Region>>,
    env: StackEnv,
    seed: u64,
}

/// What a demonstration of one landmark ends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// Cube c held, its bottom ≥ 0.021 m above the table.
    Lift(usize),
    /// Cube c stacked on the other.
    Stack(usize),
}

impl Goal {
    /// The cube the demonstrator picks up.
    pub fn top(self) -> usize {
        match self {
            Goal::Lift(c) | Goal::Stack(c) => c,
        }
    }
    /// Is the demonstration there?
    pub fn reached(self, t: &Truth) -> bool {
        match self {
            Goal::Lift(c) => t.lifted(c, GraspRule::Bottom),
            Goal::Stack(c) => t.stacked(c),
        }
    }
    /// Is observation `obs` (true state `t`) an illustration of the goal: there, and for a
    /// stack with the gripper open ([`RELEASED_GAP`])?
    pub fn illustrated(self, obs: &[f64], t: &Truth) -> bool {
        self.reached(t) && (matches!(self, Goal::Lift(_)) || finger_gap(obs) >= RELEASED_GAP)
    }
}

/// Runs one noisy demonstration toward `goal` from `env.reset(seed)` for up to `steps`
/// steps, calling `each(obs, truth, clean_action)` before every step and `each` once more
/// with no action at the end; returns the step at which the goal was first reached.
pub fn demonstrate(
    env: &mut StackEnv,
    goal: Goal,
    seed: u64,
    steps: usize,
    mut each: impl FnMut(&[f64], &Truth, Option<&[f64]>),
) -> Option<usize> {
    let (mut script, mut rng) = demo::start(env, goal.top(), seed);
    let mut obs = vec![0.0; env.obs_dim()];
    env.reset(seed, &mut obs);
    let mut first = None;
    for t in 0..steps {
        let truth = env.true_state();
        if first.is_none() && goal.reached(&truth) {
            first = Some(t);
        }
        let clean = script.act(env);
        each(&obs, &truth, Some(&clean));
        let a = noisy(&clean, DEMO_NOISE, &mut rng);
        env.step(&a, &mut obs);
    }
    let truth = env.true_state();
    if first.is_none() && goal.reached(&truth) {
        first = Some(steps);
    }
    each(&obs, &truth, None);
    first
}

impl StackTeacher {
    /// A teacher of the vertices `names` with landmarks `regions` (Stack regions), whose
    /// demonstrations run in a copy of `env` and are drawn from `seed`.
    pub fn new(names: Vec<String>, regions: Vec<Option<Region>>, env: StackEnv, seed: u64) -> Self {
        StackTeacher {
            names,
            regions,
            env,
            seed,
        }
    }

    fn region(&self, v: VertexId) -> Result<&Region, TeacherError> {
        region_of(&self.names, &self.regions, v)
    }

    /// What a demonstration must reach to illustrate vertex `v` after `path`.
    fn goal(&self, v: VertexId, path: &[VertexId]) -> Result<Goal, TeacherError> {
        match self.region(v)? {
            Region::Grasp { cube, .. } => Ok(Goal::Lift(*cube)),
            Region::Stacked { top: Some(c) } => Ok(Goal::Stack(*c)),
            Region::Stacked { top: None } => {
                // Either order: the cube the path last grasped goes on top (A if none).
                let held = path.iter().rev().find_map(|&u| match self.regions[u] {
                    Some(Region::Grasp { cube, .. }) => Some(cube),
                    _ => None,
                });
                Ok(Goal::Stack(held.unwrap_or(0)))
            }
            _ => Err(TeacherError::Unknown {
                vertex: self.names[v].clone(),
                reason: "a Stack teacher illustrates only grasp and stack landmarks".into(),
            }),
        }
    }
}

impl Teacher for StackTeacher {
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        let goal = self.goal(v, path)?;
        let mut seeds = ChaCha8Rng::seed_from_u64(request_seed(self.seed, v, path));
        let mut out = Vec::with_capacity(count);
        let mut tries = 0;
        while out.len() < count {
            if tries == count.max(1) * TRIES_PER_ILLUSTRATION {
                return Err(TeacherError::Unavailable(format!(
                    "the demonstrator reached \"{}\" in only {} of {tries} demonstrations",
                    self.names[v],
                    out.len()
                )));
            }
            tries += 1;
            let seed = seeds.next_u64();
            let mut shot: Option<Vec<f64>> = None;
            demonstrate(&mut self.env, goal, seed, DEMO_STEPS, |obs, truth, _| {
                if shot.is_none() && goal.illustrated(obs, truth) {
                    shot = Some(obs.to_vec());
                }
            });
            out.extend(shot);
        }
        Ok(out)
    }

    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError> {
        // Entered by the segment's actions, not held at its first step only: the centre reading
        // of a grasp holds at every reset (the cubes are dropped from 1 cm).
        let r = self.region(v)?;
        Ok(judge_entered(rollout, |o, t| r.contains(o, t)))
    }
}
