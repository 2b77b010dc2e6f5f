//! Policies as the planner sees them, and Algorithm 3's sequencing of edge policies into path
//! policies that switch segments by elapsed time.

/// A deterministic policy: the edge policy's mean action (tanh of the mean for RCE), as used
/// inside frozen prefixes, estimation and evaluation (`planner.md` §4).
pub trait Policy {
    /// Writes the action for `obs` into `action`.
    fn act(&self, obs: &[f64], action: &mut [f64]);

    /// Actions for `n` observations laid out row after row (batched inference over several
    /// envs); by default one row at a time.
    fn act_batch(&self, obs: &[f64], n: usize, actions: &mut [f64]) {
        if n == 0 {
            return;
        }
        let (od, ad) = (obs.len() / n, actions.len() / n);
        for (o, a) in obs.chunks_exact(od).zip(actions.chunks_exact_mut(ad)) {
            self.act(o, a);
        }
    }

    /// `n` new episodes start (run in lockstep from here): a policy with memory (Diffusion
    /// Policy's observation history and action chunks) forgets the previous ones. Memoryless
    /// policies ignore it.
    fn begin(&self, _n: usize) {}

    /// Of the `keep.len()` episodes running in lockstep, those with `keep[k]` false have ended
    /// (an evaluation dropped them from its batch); the others go on, in order, as rows
    /// 0, 1, …. A policy with memory keeps only their rows; memoryless policies ignore it.
    fn retain(&self, _keep: &[bool]) {}
}

/// Keeps the rows `k` of `rows` (each `width` long) with `keep[k]`, in order; rows past
/// `keep.len()` are dropped.
pub fn retain_rows<T: Copy>(rows: &mut Vec<T>, keep: &[bool], width: usize) {
    let mut to = 0;
    for (k, _) in keep.iter().enumerate().filter(|&(_, &y)| y) {
        if to != k {
            rows.copy_within(k * width..(k + 1) * width, to * width);
        }
        to += 1;
    }
    rows.truncate(to * width);
}

/// A path policy: edge policies run one after another, each for its horizon (Algorithm 3).
#[derive(Debug, Clone, PartialEq)]
pub struct PathPolicy<P> {
    /// (edge policy, horizon in steps), from the source onwards.
    pub segments: Vec<(P, usize)>,
}

impl<P> Default for PathPolicy<P> {
    fn default() -> Self {
        PathPolicy {
            segments: Vec::new(),
        }
    }
}

impl<P: Clone> PathPolicy<P> {
    /// sequencePolicies(π_u, π_uv): π_u for its horizon, then π_uv; horizon_v = horizon_u + horizon_uv.
    pub fn then(&self, edge_policy: P, horizon: usize) -> Self {
        let mut segments = self.segments.clone();
        segments.push((edge_policy, horizon));
        PathPolicy { segments }
    }
}

impl<P> PathPolicy<P> {
    /// horizon[π]: the sum of the segments' horizons.
    pub fn horizon(&self) -> usize {
        self.segments.iter().map(|(_, h)| h).sum()
    }

    /// The segment in charge at step `t`, and t relative to that segment's start; `None` past
    /// the horizon.
    pub fn segment_at(&self, t: usize) -> Option<(&P, usize)> {
        let mut start = 0;
        for (p, h) in &self.segments {
            if t < start + h {
                return Some((p, t - start));
            }
            start += h;
        }
        None
    }
}

impl<P: Policy> PathPolicy<P> {
    /// π_v(t): the action of the segment in charge at step `t`. Past the horizon the last segment
    /// keeps acting (an evaluation may run longer than the path's horizon).
    pub fn act(&self, t: usize, obs: &[f64], action: &mut [f64]) {
        match self.segment_at(t) {
            Some((p, _)) => p.act(obs, action),
            None => match self.segments.last() {
                Some((p, _)) => p.act(obs, action),
                None => action.fill(0.0),
            },
        }
    }
}

impl<P: Policy> PathPolicy<P> {
    /// `n` new episodes start: every segment's policy forgets the previous ones.
    pub fn begin(&self, n: usize) {
        for (p, _) in &self.segments {
            p.begin(n);
        }
    }

    /// Episodes with `keep[k]` false have ended: every segment's policy drops their rows.
    pub fn retain(&self, keep: &[bool]) {
        for (p, _) in &self.segments {
            p.retain(keep);
        }
    }

    /// π_v(t) for `n` rollouts in lockstep (all at step `t`).
    pub fn act_batch(&self, t: usize, obs: &[f64], n: usize, actions: &mut [f64]) {
        let seg = self
            .segment_at(t)
            .map(|(p, _)| p)
            .or(self.segments.last().map(|s| &s.0));
        match seg {
            Some(p) => p.act_batch(obs, n, actions),
            None => actions.fill(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Debug, PartialEq)]
    struct Const(f64);
    impl Policy for Const {
        fn act(&self, _: &[f64], a: &mut [f64]) {
            a.fill(self.0);
        }
    }

    #[test]
    fn sequencing_switches_by_elapsed_time() {
        let p = PathPolicy::default()
            .then(Const(1.0), 3)
            .then(Const(2.0), 2);
        assert_eq!(p.horizon(), 5);
        let mut a = [0.0];
        let seen: Vec<f64> = (0..7)
            .map(|t| {
                p.act(t, &[], &mut a);
                a[0]
            })
            .collect();
        assert_eq!(seen, vec![1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0]);
        assert_eq!(p.segment_at(4).map(|(c, t)| (c.0, t)), Some((2.0, 1)));
    }
}
