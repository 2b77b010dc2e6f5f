//! Checks of a task file's `[env.*]` section and of each landmark against it. They return the
//! bare message as a `String` on purpose: the caller turns it into a [`crate::diag::Diagnostic`]
//! that adds the file, line and field (the two `Result<_, String>` left in the library).

use crate::env::config::{EnvSpec, MazeLocation, MazeSpec};
use crate::env::maze::{MapError, MazeMap};
use crate::graph::Landmark;
use crate::graph::check_bounds;

/// Checks that `landmark` makes sense in `env`: its kind, and for mazes that it names a room
/// or free cell of the map.
pub fn check_landmark(env: &EnvSpec, landmark: &Landmark) -> Result<(), String> {
    match (env, landmark) {
        (EnvSpec::PointMaze(m), Landmark::Room(rc)) => maze_map(m)
            .and_then(|map| map.locate(&MazeLocation::Room(*rc), m.maze_size_scaling))
            .map(drop)
            .map_err(|e| e.to_string()),
        (EnvSpec::PointMaze(m), Landmark::Cell(ij)) => maze_map(m)
            .and_then(|map| map.locate(&MazeLocation::Cell(*ij), m.maze_size_scaling))
            .map(drop)
            .map_err(|e| e.to_string()),
        (EnvSpec::PointMaze(_), Landmark::Disk { radius, .. }) => {
            if *radius > 0.0 && radius.is_finite() {
                Ok(())
            } else {
                Err(format!("disk radius must be > 0, got {radius}"))
            }
        }
        (EnvSpec::RobosuiteStack(_), Landmark::Grasp(_) | Landmark::Stack(_)) => Ok(()),
        (EnvSpec::PointMaze(_), _) => {
            Err("a point-maze task takes `room`, `cell` or `disk` landmarks".into())
        }
        (EnvSpec::RobosuiteStack(_), _) => {
            Err("a robosuite-stack task takes `grasp` or `stack` landmarks".into())
        }
        (EnvSpec::Gymnasium(_), Landmark::ObsBox { low, high, keys }) => {
            if keys.is_empty() {
                return check_bounds(low, high);
            }
            if !low.is_empty() || !high.is_empty() {
                return Err(
                    "a box takes either `low` and `high` or `keys`, not both (components no key \
                     names are unbounded)"
                        .into(),
                );
            }
            keys.iter().try_for_each(|(k, b)| {
                check_bounds(&b.low, &b.high).map_err(|m| format!("key `{k}`: {m}"))
            })
        }
        (EnvSpec::Gymnasium(_), _) => Err("a gymnasium task takes `box` landmarks".into()),
    }
}

fn maze_map(m: &MazeSpec) -> Result<MazeMap, MapError> {
    MazeMap::from_spec(m)
}

/// Checks the env settings on their own.
pub fn check_env(env: &EnvSpec) -> Result<(), String> {
    match env {
        EnvSpec::PointMaze(m) => {
            if !(m.maze_size_scaling > 0.0 && m.maze_size_scaling.is_finite()) {
                return Err(format!(
                    "maze_size_scaling must be > 0, got {}",
                    m.maze_size_scaling
                ));
            }
            if !(m.landmark_radius > 0.0 && m.landmark_radius.is_finite()) {
                return Err(format!(
                    "landmark_radius must be > 0, got {}",
                    m.landmark_radius
                ));
            }
            if !(m.reset_noise >= 0.0 && m.reset_noise <= 0.5) {
                return Err(format!(
                    "reset_noise must be in [0, 0.5], got {}",
                    m.reset_noise
                ));
            }
            maze_map(m)
                .map_err(|e| e.to_string())?
                .locate(&m.start, m.maze_size_scaling)
                .map(drop)
                .map_err(|e| format!("start: {e}"))
        }
        EnvSpec::Gymnasium(g) => {
            if g.id.trim().is_empty() {
                return Err("id must name a registered Gymnasium env, e.g. \"Pendulum-v1\"".into());
            }
            Ok(())
        }
        EnvSpec::RobosuiteStack(s) => {
            if !(s.cube_size > 0.0 && s.x_range > 0.0 && s.min_separation >= 0.0) {
                return Err("cube_size and x_range must be > 0, min_separation ≥ 0".into());
            }
            if !(0.0..=std::f64::consts::TAU).contains(&s.yaw_range) {
                return Err(format!(
                    "yaw_range {} must be between 0 and 2π (6.283185307179586) radians",
                    s.yaw_range
                ));
            }
            if s.min_separation >= 2.0 * s.x_range {
                return Err(format!(
                    "min_separation {} cannot be met inside ±x_range {}",
                    s.min_separation, s.x_range
                ));
            }
            Ok(())
        }
    }
}
