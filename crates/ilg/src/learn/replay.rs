//! The replay buffer: transitions in insertion order, tagged with their episode, in a ring of
//! fixed capacity. Samples single transitions (SAC) or n-step windows that stay inside one
//! episode (RCE, `rce.md`: a window is truncated at its episode's end).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Transitions (s, a, r, s', terminal) with episode ids.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// Transitions held at most.
    pub capacity: usize,
    pub(crate) obs: Vec<f32>,
    pub(crate) act: Vec<f32>,
    pub(crate) next_obs: Vec<f32>,
    pub(crate) reward: Vec<f32>,
    pub(crate) terminal: Vec<bool>,
    pub(crate) episode: Vec<u64>,
    /// Transitions stored (≤ capacity).
    pub(crate) len: usize,
    /// Ring position of the next write.
    pub(crate) head: usize,
    pub(crate) current_episode: u64,
}

impl Replay {
    /// An empty buffer.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Replay {
            obs_dim,
            act_dim,
            capacity,
            obs: Vec::new(),
            act: Vec::new(),
            next_obs: Vec::new(),
            reward: Vec::new(),
            terminal: Vec::new(),
            episode: Vec::new(),
            len: 0,
            head: 0,
            current_episode: 0,
        }
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends a transition of the current episode, evicting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f64],
        act: &[f64],
        reward: f64,
        next_obs: &[f64],
        terminal: bool,
    ) {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let h = self.head;
        if self.obs.len() < self.capacity * od {
            self.obs.extend(obs.iter().map(|&x| x as f32));
            self.act.extend(act.iter().map(|&x| x as f32));
            self.next_obs.extend(next_obs.iter().map(|&x| x as f32));
            self.reward.push(reward as f32);
            self.terminal.push(terminal);
            self.episode.push(self.current_episode);
        } else {
            for (d, s) in self.obs[h * od..(h + 1) * od].iter_mut().zip(obs) {
                *d = *s as f32;
            }
            for (d, s) in self.act[h * ad..(h + 1) * ad].iter_mut().zip(act) {
                *d = *s as f32;
            }
            for (d, s) in self.next_obs[h * od..(h + 1) * od].iter_mut().zip(next_obs) {
                *d = *s as f32;
            }
            self.reward[h] = reward as f32;
            self.terminal[h] = terminal;
            self.episode[h] = self.current_episode;
        }
        self.head = (h + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Ends the current episode: later transitions belong to a new one.
    pub fn end_episode(&mut self) {
        self.current_episode += 1;
    }

    /// A uniformly drawn stored transition (its ring index).
    pub fn sample_index(&self, rng: &mut ChaCha8Rng) -> usize {
        // Ring index of the k-th oldest transition.
        let k = rng.random_range(0..self.len);
        (self.head + self.capacity - self.len + k) % self.capacity
    }

    /// For the window starting at ring index `i`: the ring index j of the transition whose
    /// next observation is s_{t+k}, and k, with k = n − 1 unless the episode (or the stored
    /// data) ends first (k ≥ 1).
    pub fn window_end(&self, i: usize, n: usize) -> (usize, usize) {
        let newest = (self.head + self.capacity - 1) % self.capacity;
        let mut j = i;
        let mut k = 1;
        while k < n.saturating_sub(1) && j != newest {
            let nj = (j + 1) % self.capacity;
            if self.episode[nj] != self.episode[i] {
                break;
            }
            j = nj;
            k += 1;
        }
        (j, k)
    }

    /// Observation s_t of ring index i.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// Action a_t of ring index i.
    pub fn action(&self, i: usize) -> &[f32] {
        &self.act[i * self.act_dim..(i + 1) * self.act_dim]
    }
    /// Next observation s_{t+1} of ring index i.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        &self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// Reward of ring index i.
    pub fn reward(&self, i: usize) -> f32 {
        self.reward[i]
    }
    /// Whether ring index i ended in a terminal state.
    pub fn terminal(&self, i: usize) -> bool {
        self.terminal[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn windows_stay_inside_an_episode_and_the_ring_evicts_the_oldest() {
        let mut r = Replay::new(1, 1, 8);
        // Episode 0: t = 0..5; episode 1: t = 10..14 (observations encode t).
        for t in 0..5 {
            r.push(&[t as f64], &[0.0], 0.0, &[t as f64 + 1.0], false);
        }
        r.end_episode();
        for t in 10..14 {
            r.push(&[t as f64], &[0.0], 0.0, &[t as f64 + 1.0], false);
        }
        assert_eq!(r.len(), 8, "capacity 8: t = 0 was evicted");
        // Ring index of t: episode 0 sits at 1..5 (0 overwritten by t = 13), episode 1 at 5, 6, 7, 0.
        let idx = |t: f32| (0..8).find(|&i| r.obs(i)[0] == t).unwrap();
        assert!((0..8).all(|i| r.obs(i)[0] != 0.0));
        let (j, k) = r.window_end(idx(2.0), 10);
        assert_eq!(
            (r.next_obs(j)[0], k),
            (5.0, 3),
            "truncated at the end of episode 0"
        );
        let (j, k) = r.window_end(idx(10.0), 3);
        assert_eq!(
            (r.next_obs(j)[0], k),
            (12.0, 2),
            "full window of n = 3: s_{{t+2}}"
        );
        let (j, k) = r.window_end(idx(12.0), 10);
        assert_eq!((r.next_obs(j)[0], k), (14.0, 2), "stops at the newest data");
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut seen = [false; 8];
        for _ in 0..200 {
            seen[r.sample_index(&mut rng)] = true;
        }
        assert!(seen.iter().all(|s| *s));
    }
}
