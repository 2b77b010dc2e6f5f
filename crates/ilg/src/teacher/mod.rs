//! The teacher interface (Section 3.3): illustrations of a landmark and success queries on a
//! rollout. [`TeacherLog`] wraps any teacher and counts and records everything it serves.

use serde::{Deserialize, Serialize};

use crate::graph::VertexId;

pub mod given;
pub mod maze;
pub mod region;
pub mod remote;
#[cfg(feature = "stack")]
pub mod stack;

/// The observations of one rollout segment, flat: step t is `obs[t*dim..(t+1)*dim]`, t = 0 the
/// state before the segment's first action; beside them, for envs that have one, the true state
/// a simulated teacher judges ([`crate::env::Env::truth`]), `truth_dim` values per step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rollout {
    /// Length of one observation.
    pub dim: usize,
    /// All observations, one after another.
    pub obs: Vec<f64>,
    /// Length of one true state (0: none).
    pub truth_dim: usize,
    /// All true states, one after another.
    pub truth: Vec<f64>,
}

impl Rollout {
    /// An empty rollout of observations of length `dim`.
    pub fn new(dim: usize) -> Self {
        Rollout::with_truth(dim, 0)
    }
    /// An empty rollout of observations of length `dim` and true states of `truth_dim`.
    pub fn with_truth(dim: usize, truth_dim: usize) -> Self {
        Rollout {
            dim,
            obs: Vec::new(),
            truth_dim,
            truth: Vec::new(),
        }
    }
    /// True state t (empty if the rollout has none).
    pub fn truth_at(&self, t: usize) -> &[f64] {
        &self.truth[t * self.truth_dim..(t + 1) * self.truth_dim]
    }
    /// Appends one observation and its true state (`truth_dim` values).
    pub fn push_with(&mut self, obs: &[f64], truth: &[f64]) {
        debug_assert_eq!(truth.len(), self.truth_dim);
        self.push(obs);
        self.truth.extend_from_slice(truth);
    }
    /// Number of observations.
    pub fn len(&self) -> usize {
        self.obs.len().checked_div(self.dim).unwrap_or(0)
    }
    /// True if the rollout holds no observation.
    pub fn is_empty(&self) -> bool {
        self.obs.is_empty()
    }
    /// Observation t.
    pub fn at(&self, t: usize) -> &[f64] {
        &self.obs[t * self.dim..(t + 1) * self.dim]
    }
    /// Appends one observation.
    pub fn push(&mut self, obs: &[f64]) {
        debug_assert_eq!(obs.len(), self.dim);
        self.obs.extend_from_slice(obs);
    }
}

/// The teacher's answer to a success query.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Verdict {
    /// Is the last state of the rollout in the landmark?
    pub success: bool,
    /// On success, the first step at which the rollout was in the landmark (the
    /// success-timestep enrichment of App. D.1).
    pub entry_step: Option<usize>,
}

/// Why a teacher could not answer.
#[derive(Debug, thiserror::Error)]
pub enum TeacherError {
    /// The teacher has no definition of this vertex's landmark.
    #[error("the teacher cannot illustrate or judge vertex \"{vertex}\": {reason}")]
    Unknown {
        /// The vertex's name.
        vertex: String,
        /// What is missing.
        reason: String,
    },
    /// A human or remote teacher went away.
    #[error("the teacher did not answer: {0}")]
    Unavailable(String),
}

/// A source of illustrations and success judgements for landmarks.
pub trait Teacher {
    /// `count` observations inside vertex `v`'s landmark; `path` is the vertex sequence from the
    /// source to the edge's source (it matters: StackChoice's `stack` depends on the cube held).
    /// The same request must get the same answer.
    fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError>;

    /// Judges the last observation of `rollout` against vertex `v`'s landmark.
    fn query_success(&mut self, v: VertexId, rollout: &Rollout) -> Result<Verdict, TeacherError>;
}

/// How much the teacher was asked: the human burden, part of every result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TeacherCounts {
    /// Distinct illustration requests served (a repeated request, same vertex, path and
    /// count, is answered with what was handed out before and not counted again).
    pub illustration_requests: u64,
    /// Observations handed out over the distinct requests.
    pub illustrations: u64,
    /// Success queries answered.
    pub queries: u64,
    /// Queries answered "success".
    pub successes: u64,
}

/// One thing the teacher served, for the run's teacher log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TeacherEvent {
    /// An illustration request.
    Illustration {
        /// Vertex illustrated.
        vertex: VertexId,
        /// Path the request came with.
        path: Vec<VertexId>,
        /// Observations served.
        count: usize,
    },
    /// A success query.
    Query {
        /// Vertex judged.
        vertex: VertexId,
        /// The answer.
        verdict: Verdict,
    },
}

/// An illustration request: vertex, path, count.
type RequestKey = (VertexId, Vec<VertexId>, usize);

/// Wraps a teacher; counts and records every illustration and query it serves. Illustrations
/// are asked once per (vertex, path, count): later intervals on the same edge get the same
/// observations back without asking the teacher again.
pub struct TeacherLog<T> {
    inner: T,
    counts: TeacherCounts,
    events: Vec<TeacherEvent>,
    given: std::collections::HashMap<RequestKey, Vec<Vec<f64>>>,
}

impl<T: Teacher> TeacherLog<T> {
    /// Starts counting from zero.
    pub fn new(inner: T) -> Self {
        TeacherLog {
            inner,
            counts: TeacherCounts::default(),
            events: Vec::new(),
            given: Default::default(),
        }
    }
    /// Resumes counting from checkpointed counts and events.
    pub fn restore(inner: T, counts: TeacherCounts, events: Vec<TeacherEvent>) -> Self {
        TeacherLog {
            inner,
            counts,
            events,
            given: Default::default(),
        }
    }
    /// The counts so far.
    pub fn counts(&self) -> TeacherCounts {
        self.counts
    }
    /// Every event so far, in order.
    pub fn events(&self) -> &[TeacherEvent] {
        &self.events
    }
    /// The wrapped teacher.
    pub fn inner(&self) -> &T {
        &self.inner
    }
    /// The wrapped teacher, to replace it (a person taking over from the simulated teacher).
    pub fn inner_mut(&mut self) -> &mut T {
        &mut self.inner
    }
    /// Asks for an illustration and counts it, unless the same request was served before.
    pub fn request_illustration(
        &mut self,
        v: VertexId,
        path: &[VertexId],
        count: usize,
    ) -> Result<Vec<Vec<f64>>, TeacherError> {
        let key = (v, path.to_vec(), count);
        if let Some(obs) = self.given.get(&key) {
            return Ok(obs.clone());
        }
        let obs = self.inner.request_illustration(v, path, count)?;
        self.given.insert(key, obs.clone());
        // Served before a resume: the events say so (the teacher answers a request the same
        // way every time; a checkpoint keeps the events, not the observations).
        let seen = self.events.iter().any(|e| {
            matches!(e, TeacherEvent::Illustration { vertex, path: p, count: c }
                if *vertex == v && p == path && *c == count)
        });
        if seen {
            return Ok(obs);
        }
        self.counts.illustration_requests += 1;
        self.counts.illustrations += obs.len() as u64;
        self.events.push(TeacherEvent::Illustration {
            vertex: v,
            path: path.to_vec(),
            count: obs.len(),
        });
        Ok(obs)
    }
    /// Asks a success query and counts it.
    pub fn query_success(
        &mut self,
        v: VertexId,
        rollout: &Rollout,
    ) -> Result<Verdict, TeacherError> {
        let verdict = self.inner.query_success(v, rollout)?;
        self.counts.queries += 1;
        self.counts.successes += verdict.success as u64;
        self.events.push(TeacherEvent::Query { vertex: v, verdict });
        Ok(verdict)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Answers every request with `count` copies of the number of requests it has seen.
    struct Counting(u64);

    impl Teacher for Counting {
        fn request_illustration(
            &mut self,
            _v: VertexId,
            _path: &[VertexId],
            count: usize,
        ) -> Result<Vec<Vec<f64>>, TeacherError> {
            self.0 += 1;
            Ok(vec![vec![self.0 as f64]; count])
        }
        fn query_success(&mut self, _v: VertexId, _r: &Rollout) -> Result<Verdict, TeacherError> {
            Ok(Verdict {
                success: false,
                entry_step: None,
            })
        }
    }

    #[test]
    fn a_repeated_illustration_request_is_served_once_and_counted_once() {
        let mut log = TeacherLog::new(Counting(0));
        let a = log.request_illustration(2, &[0, 1], 3).unwrap();
        let b = log.request_illustration(2, &[0, 1], 3).unwrap();
        assert_eq!(a, b);
        assert_eq!(log.inner().0, 1, "the teacher was asked once");
        log.request_illustration(2, &[0, 3], 3).unwrap();
        let c = log.counts();
        assert_eq!((c.illustration_requests, c.illustrations), (2, 6));
        assert_eq!(log.events().len(), 2);
        // After a resume (counts and events restored, no observations), the old request is
        // asked of the teacher again but not counted again.
        let mut resumed = TeacherLog::restore(Counting(0), c, log.events().to_vec());
        resumed.request_illustration(2, &[0, 1], 3).unwrap();
        assert_eq!(resumed.counts(), c);
        assert_eq!(resumed.events().len(), 2);
    }
}
