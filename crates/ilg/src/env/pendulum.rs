//! Gymnasium's Pendulum-v1 (g = 10, m = l = 1, dt 0.05, max speed 8, max torque 2, 200-step
//! limit), to validate SAC against public results. Observation (cos θ, sin θ, θ̇), reward
//! −(θ_norm² + 0.1·θ̇² + 0.001·u²) from the state before the step.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{Env, Outcome};

/// Steps per episode (Gymnasium's TimeLimit).
pub const EPISODE_STEPS: usize = 200;
const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;

/// The pendulum's state (θ, θ̇) and the step count of the episode.
#[derive(Debug, Clone, Default)]
pub struct Pendulum {
    /// Angle (rad), 0 upright.
    pub theta: f64,
    /// Angular velocity (rad/s).
    pub theta_dot: f64,
    steps: usize,
}

fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Pendulum {
    /// Writes the observation; Gymnasium emits it as float32, so round through f32.
    fn write_obs(&self, obs: &mut [f64]) {
        obs[0] = self.theta.cos() as f32 as f64;
        obs[1] = self.theta.sin() as f32 as f64;
        obs[2] = self.theta_dot as f32 as f64;
    }

    /// Sets the state directly (as the fixture does after reset).
    pub fn set_state(&mut self, theta: f64, theta_dot: f64, obs: &mut [f64]) {
        self.theta = theta;
        self.theta_dot = theta_dot;
        self.steps = 0;
        self.write_obs(obs);
    }
}

impl Env for Pendulum {
    fn obs_dim(&self) -> usize {
        3
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn reset(&mut self, seed: u64, obs: &mut [f64]) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let theta = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let theta_dot = rng.random_range(-1.0..1.0);
        self.set_state(theta, theta_dot, obs);
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Outcome {
        // The policy's action in [−1, 1] is not rescaled: Gymnasium's Pendulum takes torque in
        // [−2, 2] and clips. Callers scale if they want the full range.
        // Gymnasium's action is a float32 array, and under NumPy's promotion rules (NEP 50) a
        // float32 times a Python float stays float32: the torque terms are float32 products.
        let u = (action[0] as f32).clamp(-MAX_TORQUE as f32, MAX_TORQUE as f32);
        let (th, thdot) = (self.theta, self.theta_dot);
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + (0.001f32 * (u * u)) as f64;
        let torque = (3.0f32 * u) as f64;
        let new_thdot =
            (thdot + (3.0 * G / 2.0 * th.sin() + torque) * DT).clamp(-MAX_SPEED, MAX_SPEED);
        self.theta = th + new_thdot * DT;
        self.theta_dot = new_thdot;
        self.steps += 1;
        self.write_obs(obs);
        Outcome {
            reward: -cost,
            terminated: false,
            truncated: self.steps >= EPISODE_STEPS,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Fixture {
        episodes: Vec<Episode>,
    }
    #[derive(Deserialize)]
    struct Episode {
        init_state: [f64; 2],
        actions: Vec<[f64; 1]>,
        obs: Vec<[f64; 3]>,
        rewards: Vec<f64>,
    }

    #[test]
    fn replays_gymnasium_pendulum_step_for_step() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/pendulum/pendulum_v1.json"
        );
        let f: Fixture = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        assert_eq!(f.episodes.len(), 4);
        let mut env = Pendulum::default();
        let mut obs = [0.0; 3];
        let (mut worst_obs, mut worst_r): (f64, f64) = (0.0, 0.0);
        for ep in &f.episodes {
            env.set_state(ep.init_state[0], ep.init_state[1], &mut obs);
            for (k, a) in ep.actions.iter().enumerate() {
                let out = env.step(a, &mut obs);
                for (o, want) in obs.iter().zip(&ep.obs[k]) {
                    worst_obs = worst_obs.max((o - want).abs());
                }
                worst_r = worst_r.max((out.reward - ep.rewards[k]).abs());
                assert_eq!(out.truncated, k + 1 == EPISODE_STEPS);
            }
        }
        assert!(worst_obs <= 1e-5, "observation deviation {worst_obs:e}");
        assert!(worst_r <= 1e-9, "reward deviation {worst_r:e}");
    }
}
