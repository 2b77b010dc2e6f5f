"""Peer side of bench/maze: Gymnasium-Robotics' PointMaze (MuJoCo) through the same actions."""
import json
import sys
import time

import numpy as np
from gymnasium_robotics.envs.maze.point_maze import PointMazeEnv

grid = json.load(open(sys.argv[1]))
actions = np.fromfile(sys.argv[2], dtype="<f8").reshape(-1, 2)
env = PointMazeEnv(maze_map=grid, reward_type="sparse", continuing_task=True, reset_target=False)
env.reset(seed=0)
# Same start as the Rust side: room (2, 0)'s centre, cell (15, 3), at rest.
start = np.array([(3 + 0.5) - len(grid[0]) / 2, len(grid) / 2 - (15 + 0.5)])
env.unwrapped.data.qpos[:] = start
env.unwrapped.data.qvel[:] = 0
import mujoco

mujoco.mj_forward(env.unwrapped.model, env.unwrapped.data)
qpos_200 = None
t = time.perf_counter()
for k, a in enumerate(actions):
    env.step(a)
    if k == 199:
        qpos_200 = env.unwrapped.data.qpos.tolist()
secs = time.perf_counter() - t
print(json.dumps({"steps": len(actions), "seconds": secs, "qpos_200": qpos_200}))
