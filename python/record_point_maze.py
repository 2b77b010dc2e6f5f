"""Records Gymnasium-Robotics PointMaze (MuJoCo) trajectories on random maps, in the schema of
crates/ilg/tests/data/pointmaze/README.md, so that ilg's point-mass simulator can be checked
against MuJoCo on maps no fixture has (the default suite's
`the_maze_simulator_matches_mujoco_on_random_maps`, with a new seed each run).

    python record_point_maze.py OUT_DIR --seed N [--maps 3] [--episodes 4] [--steps 300]

Writes OUT_DIR/map-K.json for K = 0..maps-1. Each map is a random grid (5 to 12 cells a side,
walls around it, interior cells walls with probability 0.2 to 0.4) at a random cell size (0.3 to
1.3 m); episodes start at a free cell's centre, offset by up to a fifth of a cell, at rest or
moving (some above the 5 m/s clip), and follow piecewise-constant random actions up to 1.3 in
each component (the env clips them to 1), held 3 to 40 steps, so the ball reaches speed and
meets walls, corners and doors head-on and at a slant.

Needs gymnasium-robotics 1.4.2 and mujoco 3.3.7 (scripts/setup-gym's venv).
"""

import argparse
import json
import os

import mujoco
import numpy as np
from gymnasium_robotics.envs.maze.maze_v4 import MazeEnv
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv


def scaled_point_maze(maze_map, scale):
    """PointMazeEnv with cell size `scale`: PointMazeEnv passes maze_size_scaling=1 to
    MazeEnv.__init__, so a class put between the two in the MRO substitutes `scale`."""

    class Scaled(MazeEnv):
        def __init__(self, *args, **kwargs):
            kwargs["maze_size_scaling"] = scale
            super().__init__(*args, **kwargs)

    class ScaledPointMaze(PointMazeEnv, Scaled):
        pass

    return ScaledPointMaze(
        maze_map=maze_map, reward_type="sparse", continuing_task=True, reset_target=False
    )


def random_map(rng):
    while True:
        width, length = rng.integers(5, 13, size=2)
        p = rng.uniform(0.2, 0.4)
        grid = (rng.random((length, width)) < p).astype(int)
        grid[0, :] = grid[-1, :] = 1
        grid[:, 0] = grid[:, -1] = 1
        if (grid == 0).sum() >= 4:
            return grid.tolist()


def episode(env, grid, scale, rng, steps):
    length, width = len(grid), len(grid[0])
    free = [(i, j) for i in range(length) for j in range(width) if grid[i][j] == 0]
    i, j = free[rng.integers(len(free))]
    centre = np.array([(j + 0.5) * scale - width * scale / 2, length * scale / 2 - (i + 0.5) * scale])
    qpos = centre + rng.uniform(-0.2, 0.2, size=2) * scale
    kind = rng.integers(3)
    qvel = np.zeros(2) if kind == 0 else rng.uniform(-3, 3, size=2) if kind == 1 else rng.uniform(-7, 7, size=2)
    env.reset(seed=int(rng.integers(1 << 31)))
    data = env.point_env.data
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    mujoco.mj_forward(env.point_env.model, data)
    out = {"init_qpos": qpos.tolist(), "init_qvel": qvel.tolist(), "actions": [], "qpos": [], "qvel": []}
    action, hold = np.zeros(2), 0
    for _ in range(steps):
        if hold == 0:
            action = rng.uniform(-1.3, 1.3, size=2)
            # f32-exact, as the fixtures' actions are.
            action = action.astype(np.float32).astype(np.float64)
            hold = int(rng.integers(3, 41))
        hold -= 1
        obs, *_ = env.step(action.copy())
        out["actions"].append(action.tolist())
        out["qpos"].append(obs["observation"][:2].tolist())
        out["qvel"].append(obs["observation"][2:4].tolist())
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--maps", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--steps", type=int, default=300)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    os.makedirs(a.out, exist_ok=True)
    for k in range(a.maps):
        grid = random_map(rng)
        scale = float(rng.choice([0.3, 0.45, 0.6, 0.72, 1.0, 1.3]))
        env = scaled_point_maze(grid, scale)
        walls = env.point_env.model.geom_size
        rec = {
            "source": f"gymnasium-robotics PointMaze, mujoco {mujoco.__version__}, record_point_maze.py --seed {a.seed}",
            "maze_map": grid,
            "maze_size_scaling": scale,
            "maze_height": 0.4,
            "dt": float(env.point_env.model.opt.timestep) * env.point_env.frame_skip,
            "wall_geoms": int(len(walls)),
            "episodes": [episode(env, grid, scale, rng, a.steps) for _ in range(a.episodes)],
        }
        env.close()
        with open(os.path.join(a.out, f"map-{k}.json"), "w") as f:
            json.dump(rec, f)


if __name__ == "__main__":
    main()
