"""Writes point-maze-right.jsonl: states of PointMaze_Medium-v3's ball (qpos x, y then qvel
vx, vy) in the "right" cell of point-maze-medium-via.toml, for `illustration_states` there.
The cell (row 2, column 5) spans x, y in [1, 2]; the ball (radius 0.1) is put uniformly in
[1.15, 1.85]², inside the landmark's box [1.1, 1.9]² and clear of the wall below, with
velocities uniform in ±0.5 m/s (not exact zeros, which no rollout produces). The goal part of
each observation is what the env's reset draws (ilg resets before each state).
Deterministic: `python make_point_maze_states.py`.
"""

import json
import random

rng = random.Random(0)
with open("point-maze-right.jsonl", "w") as f:
    for _ in range(50):
        x, y = rng.uniform(1.15, 1.85), rng.uniform(1.15, 1.85)
        vx, vy = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        f.write(json.dumps([x, y, vx, vy]) + "\n")
