"""ilg's bridge to Gymnasium environments: one process hosts any number of env instances and
answers one JSON request per line on stdin with one JSON line on stdout.

Requests ("id" names an instance):
  {"op": "make", "id": k, "env": "Pendulum-v1", "kwargs": {...}}
      -> {"obs_dim": n, "act_dim": m, "act_low": [...], "act_high": [...]}
  {"op": "reset", "id": k, "seed": s}             -> {"obs": [...]}
  {"op": "step", "id": k, "action": [...]}        -> {"obs": [...], "reward": r,
                                                      "terminated": b, "truncated": b}
  {"op": "set", "id": k, "attr": "state", "value": [...]}   sets env.unwrapped.<attr>
      (a float array) and returns {"obs": [...]} if the env has _get_obs, else {}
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
                envs[k] = env
                obs_shape = env.observation_space.shape
                rep = {
                    "obs_dim": int(np.prod(obs_shape)),
                    "act_dim": int(np.prod(space.shape)),
                    "act_low": flat(space.low),
                    "act_high": flat(space.high),
                }
            elif op == "reset":
                obs, _ = envs[k].reset(seed=int(req["seed"]) % (2**63))
                rep = {"obs": flat(obs)}
            elif op == "step":
                env = envs[k]
                action = np.asarray(req["action"], dtype=env.action_space.dtype).reshape(
                    env.action_space.shape
                )
                obs, r, term, trunc, _ = env.step(action)
                rep = {
                    "obs": flat(obs),
                    "reward": float(r),
                    "terminated": bool(term),
                    "truncated": bool(trunc),
                }
            elif op == "set":
                u = envs[k].unwrapped
                setattr(u, req["attr"], np.asarray(req["value"], dtype=np.float64))
                rep = {"obs": flat(u._get_obs())} if hasattr(u, "_get_obs") else {}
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
