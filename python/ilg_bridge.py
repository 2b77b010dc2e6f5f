"""ilg's bridge to Gymnasium environments: one process hosts any number of env instances and
answers one JSON request per line on stdin with one JSON line on stdout.

Requests ("id" names an instance):
  {"op": "make", "id": k, "env": "Pendulum-v1", "kwargs": {...}}
      -> {"obs_dim": n, "act_dim": m, "act_low": [...], "act_high": [...],
          "obs_keys": [[name, size], ...]}
      A Dict observation space (Gymnasium-Robotics' PointMaze, Fetch) is flattened: its Box
      parts in the space's own key order (Gymnasium sorts the keys of a plain dict), nested
      Dicts depth first with names joined by "."; obs_keys lists them in that order (empty
      for a Box observation space).
  {"op": "reset", "id": k, "seed": s}             -> {"obs": [...]}
  {"op": "step", "id": k, "action": [...]}        -> {"obs": [...], "reward": r,
                                                      "terminated": b, "truncated": b}
  {"op": "set", "id": k, "attr": "state", "value": [...]}   sets env.unwrapped.<attr>
      (a float array) and returns {"obs": [...]} if the env has _get_obs, else {}
  {"op": "observe", "id": k, "state": [...]}     -> {"obs": [...]}: puts the env in `state` and
      reads its observation: a MuJoCo env's qpos then qvel (set_state; for Gymnasium-Robotics'
      mazes those of the ball or ant they wrap, the goal staying as the last reset drew it),
      else the unwrapped env's `state` attribute (classic control, e.g. Pendulum's
      [theta, theta_dot])
  {"op": "maze", "id": k}                         -> {"map": [[0 or 1, ...], ...], "scaling": s}:
      a Gymnasium-Robotics maze's grid (1 = wall; its "r", "g", "c" cells are 0) and cell size
  {"op": "close", "id": k}                        -> {}
Any failure answers {"error": "..."} and the process keeps serving. Floats are written with
repr, which round-trips float64 exactly.
"""

import json
import sys
import traceback

import numpy as np


def flat(x):
    return [float(v) for v in np.asarray(x, dtype=np.float64).ravel()]


def layout(space, prefix=""):
    """The (name, size) parts of an observation space, in the order flat_obs writes them."""
    import gymnasium as gym

    if isinstance(space, gym.spaces.Dict):
        parts = []
        for key, sub in space.spaces.items():
            parts += layout(sub, f"{prefix}{key}.")
        return parts
    if isinstance(space, gym.spaces.Box):
        return [(prefix[:-1], int(np.prod(space.shape)))]
    raise ValueError(f"only Box and Dict-of-Box observation spaces are bridged, not {space}")


def flat_obs(space, obs):
    """The observation as one list of floats, Dict parts in layout's order."""
    import gymnasium as gym

    if isinstance(space, gym.spaces.Dict):
        out = []
        for key, sub in space.spaces.items():
            out += flat_obs(sub, obs[key])
        return out
    return flat(obs)


def mujoco_part(u):
    """The MuJoCo env holding u's physical state: u itself, or the one it wraps as an attribute
    (Gymnasium-Robotics' mazes: PointMaze's point_env, AntMaze's ant_env); None if neither."""
    def is_sim(x):
        return hasattr(x, "model") and hasattr(x, "set_state") and hasattr(x, "_get_obs")

    if is_sim(u):
        return u
    return next((x for x in vars(u).values() if is_sim(x)), None)


def observe(u, state):
    """Puts the unwrapped env u in `state` and returns its observation (see "observe" above)."""
    state = np.asarray(state, dtype=np.float64)
    sim = mujoco_part(u)
    if sim is not None:
        nq, nv = sim.model.nq, sim.model.nv
        if state.shape != (nq + nv,):
            raise ValueError(f"a state of {state.size} values; this MuJoCo env's is qpos ({nq}) then qvel ({nv})")
        sim.set_state(state[:nq], state[nq:])
        if sim is u:
            return u._get_obs()
        # A wrapper builds its observation from the inner env's: PointMaze's
        # _get_obs(point_obs), where the ball's _get_obs returns (point_obs, info).
        inner = sim._get_obs()
        return u._get_obs(inner[0] if isinstance(inner, tuple) else inner)
    if hasattr(u, "state"):
        old = np.asarray(u.state, dtype=np.float64)
        if old.shape != state.shape:
            raise ValueError(f"a state of {state.size} values; this env's `state` has {old.size}")
        u.state = state
        if not hasattr(u, "_get_obs"):
            raise ValueError("this env cannot say the observation of a state (no _get_obs)")
        return u._get_obs()
    raise ValueError("this env cannot be put in a state (no MuJoCo set_state, no `state`)")


def main():
    import gymnasium as gym

    envs = {}
    out = sys.stdout
    for line in sys.stdin:
        line = line.strip()
        if not line:
            continue
        try:
            req = json.loads(line)
            op, k = req["op"], req.get("id")
            if op == "make":
                env = gym.make(req["env"], **req.get("kwargs", {}))
                space = env.action_space
                if not isinstance(space, gym.spaces.Box):
                    raise ValueError(f"{req['env']}: only Box action spaces are bridged, not {space}")
                parts = layout(env.observation_space)
                envs[k] = env
                rep = {
                    "obs_dim": sum(n for _, n in parts),
                    "obs_keys": [[name, n] for name, n in parts if name],
                    "act_dim": int(np.prod(space.shape)),
                    "act_low": flat(space.low),
                    "act_high": flat(space.high),
                }
            elif op == "reset":
                env = envs[k]
                obs, _ = env.reset(seed=int(req["seed"]) % (2**63))
                rep = {"obs": flat_obs(env.observation_space, obs)}
            elif op == "step":
                env = envs[k]
                action = np.asarray(req["action"], dtype=env.action_space.dtype).reshape(
                    env.action_space.shape
                )
                obs, r, term, trunc, _ = env.step(action)
                rep = {
                    "obs": flat_obs(env.observation_space, obs),
                    "reward": float(r),
                    "terminated": bool(term),
                    "truncated": bool(trunc),
                }
            elif op == "set":
                env = envs[k]
                u = env.unwrapped
                setattr(u, req["attr"], np.asarray(req["value"], dtype=np.float64))
                rep = {"obs": flat_obs(env.observation_space, u._get_obs())} if hasattr(u, "_get_obs") else {}
            elif op == "observe":
                env = envs[k]
                rep = {"obs": flat_obs(env.observation_space, observe(env.unwrapped, req["state"]))}
            elif op == "maze":
                u = envs[k].unwrapped
                if not hasattr(u, "maze"):
                    raise ValueError("this env is not a Gymnasium-Robotics maze (no `maze`)")
                grid = [[1 if c == 1 else 0 for c in row] for row in u.maze.maze_map]
                rep = {"map": grid, "scaling": float(u.maze.maze_size_scaling)}
            elif op == "close":
                envs.pop(k).close()
                rep = {}
            else:
                raise ValueError(f"unknown op {op!r}")
        except Exception as e:  # answer every request, keep serving
            rep = {"error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc(limit=3)}
        out.write(json.dumps(rep) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
