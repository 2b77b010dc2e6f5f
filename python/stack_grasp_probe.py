#!/usr/bin/env python3
"""What a Stack run's grasp edge has collected, and what its critic makes of it.

Reads one checkpoint of an `ilg train` run on a Stack task (edge `--edge N` of the task file,
0 by default: the first, `start -> grasp A` in StackAB and StackChoice, `start -> grasp B` in
StackBA, with `--cube B`; it must have trained, since a checkpoint holds only edges with a
learner) and prints, from its replay buffer, actor and
critic:

  * per 100k edge steps written (the newest first), how many collected episodes grasped cube X
    and lifted it (its centre >= 0.841 m, i.e. its bottom >= 0.021 m above the 0.8 m table,
    the end effector within 2 cm of it, the fingers 3.5-6 cm apart);
  * the actor's std on recent replay states;
  * the critic's C(s, pi(s)) on the illustrations, on recent replay, on the collected grasps,
    and on the collected grasp nearest each illustration.

Observation layout: robosuite's 55-D Stack observation as `docs/stack.md` gives it (cube A's
position at 32-34, cube B's at 39-41, gripper-to-cube vectors at 46-48 / 49-51, finger
positions at 28-29). Needs numpy only; `target/stack-venv/bin/python` has it.

With `--held-out OTHER/checkpoints/ckpt-MMMMMM` (another run of the same task: of the same
seed with more illustrations, whose first ones are this run's since the teacher draws them in
order, or of another seed, which shares none), it also prints the critic's C on the other
run's illustrations of the edge's landmark that this run never saw, and how C on those
moves when one observation group (joint angles, end-effector pose, cube quaternions, ...) is
taken from the nearest of this run's own illustrations: which components the classifier's
"looks like an illustration" rests on.

Usage: python/stack_grasp_probe.py RUN/checkpoints/ckpt-NNNNNN [--cube A|B] [--edge N]
       [--held-out OTHER/checkpoints/ckpt-MMMMMM]
"""

import argparse
import json
import struct
import sys

import numpy as np

OBS, ACT = 55, 7
TABLE_TOP, LIFT = 0.8, 0.021
HALF = 0.02  # half the cube side (0.04 m cubes)


def load(path, edge):
    try:
        f = open(path, "rb")
    except OSError as e:
        sys.exit(f"stack_grasp_probe: {path}: {e.strerror} (a run keeps only its newest checkpoint)")
    with f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        base = 8 + n

        def get(key):
            v = header[key]
            s, e = v["data_offsets"]
            f.seek(base + s)
            dt = {"F32": np.float32, "U64": np.uint64, "U8": np.uint8}[v["dtype"]]
            return np.frombuffer(f.read(e - s), dt).reshape(v["shape"])

        meta = json.loads(header["__metadata__"]["ilg"])
        if f"edge{edge}.dims" not in meta:
            sys.exit(f"stack_grasp_probe: {path} holds no learner of edge {edge} (edges: {meta.get('edges')})")
        keys = ["actor", "critic0", "examples", "replay.obs", "replay.episode"]
        return {k.split(".", 1)[1]: v for k, v in meta.items() if k.startswith(f"edge{edge}.")}, {
            k: get(f"edge{edge}." + k) for k in keys
        }


# The 55-D observation's groups (docs/stack.md).
GROUPS = {
    "joint cos": (0, 7), "joint sin": (7, 14), "joint vel": (14, 21), "eef pos": (21, 24),
    "eef quat": (24, 28), "fingers": (28, 30), "finger vel": (30, 32), "cube A pos": (32, 35),
    "cube A quat": (35, 39), "cube B pos": (39, 42), "cube B quat": (42, 46),
    "gripper to A": (46, 49), "gripper to B": (49, 52), "A to B": (52, 55),
}


def held_out(critic, ex, other):
    """C on `other`'s illustrations not among `ex`, and with one group taken from `ex`."""
    d = np.linalg.norm(other[:, None, :] - ex[None], axis=2)
    held = other[d.min(1) > 1e-6]
    if not len(held):
        print("held-out illustrations: none (the other run's illustrations are all this run's)")
        return
    base = critic(held)
    print(f"critic C on {len(held)} held-out illustrations: mean {base.mean():.3f}, median {np.median(base):.3f} "
          f"(this run's own {len(ex)}: {critic(ex).mean():.3f})")
    print("  with one group taken from the nearest own illustration (nearest in the other groups):")
    for name, spans in [(k, [v]) for k, v in GROUPS.items()] + [("cube A+B quats", [(35, 39), (42, 46)])]:
        keep = np.ones(OBS, bool)
        for lo, hi in spans:
            keep[lo:hi] = False
        nn = np.linalg.norm((held[:, None, :] - ex[None])[:, :, keep], axis=2).argmin(1)
        x = held.copy()
        x[:, ~keep] = ex[nn][:, ~keep]
        print(f"    {name:15s} {critic(x).mean():.3f}")


def hidden_of(n_params, inp, out):
    # inp*h + h + h*h + h + h*out + out = n  =>  h^2 + (inp + out + 2) h + out - n = 0
    b = inp + out + 2
    h = int(round((-b + (b * b - 4 * (out - n_params)) ** 0.5) / 2))
    if h * h + b * h + out != n_params:
        sys.exit(f"stack_grasp_probe: {n_params} parameters are not a 2-hidden-layer MLP {inp}->h->h->{out}")
    return h


def mlp(p, sizes, x):
    off = 0
    for layer, (i, o) in enumerate(zip(sizes[:-1], sizes[1:])):
        w = p[off : off + i * o].reshape(i, o)
        off += i * o
        x = x @ w + p[off : off + o]
        off += o
        if layer < len(sizes) - 2:
            x = np.maximum(x, 0)
    return x


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--cube", choices=["A", "B"], default="A")
    ap.add_argument("--edge", type=int, default=0)
    ap.add_argument("--held-out", metavar="CKPT", help="a checkpoint of a run with more illustrations")
    args = ap.parse_args()
    meta, t = load(args.checkpoint + "/learner.safetensors", args.edge)
    dims = json.loads(meta["dims"])
    if dims != [OBS, ACT]:
        sys.exit(f"stack_grasp_probe: edge {args.edge} has dims {dims}, not a Stack edge [55, 7]")
    h_actor = hidden_of(t["actor"].size, OBS, 2 * ACT)
    h_critic = hidden_of(t["critic0"].size, OBS + ACT, 1)
    # The replay's state: (obs dim, act dim, capacity, rows held, next row to write, episode).
    _, _, capacity, filled, head, _ = json.loads(meta["replay.state"])
    written = json.loads(meta["counters"])[0]  # edge steps the learner has taken
    obs = t["replay.obs"].reshape(-1, OBS)[:filled]
    ep = t["replay.episode"][:filled]
    ex = t["examples"].reshape(-1, OBS)

    def policy(x):
        o = mlp(t["actor"], [OBS, h_actor, h_actor, 2 * ACT], x)
        return np.tanh(o[:, :ACT]), 1e-3 + np.logaddexp(0, o[:, ACT:])

    def critic(x):
        z = mlp(t["critic0"], [OBS + ACT, h_critic, h_critic, 1], np.concatenate([x, policy(x)[0]], 1))
        return 1 / (1 + np.exp(-z[:, 0]))

    cz = 34 if args.cube == "A" else 41
    rel = slice(46, 49) if args.cube == "A" else slice(49, 52)
    fingers = obs[:, 28] - obs[:, 29]
    grasped = (
        (obs[:, cz] >= TABLE_TOP + HALF + LIFT)
        & (np.linalg.norm(obs[:, rel], axis=1) < 0.02)
        & (fingers > 0.035)
        & (fingers < 0.06)
    )
    age = (head - 1 - np.arange(filled)) % capacity
    print(f"{args.checkpoint}: {written:,} edge steps written, replay holds {filled:,}; actor {h_actor}, critic {h_critic} units")
    if filled == 0:
        # A settled edge (learned or abandoned) is never trained again; its replay is dropped.
        print("the replay is empty (the planner settled this edge and its transitions were dropped, or it never stepped)")
        print(f"critic C(s, pi(s)): illustrations {critic(ex).mean():.3f}")
    else:
        print(f"collected episodes that grasped cube {args.cube} and lifted it >= {LIFT} m:")
        for lo in range(0, filled, 100_000):
            m = (age >= lo) & (age < lo + 100_000)
            eps = set(ep[m].tolist())
            hit = set(ep[m & grasped].tolist())
            print(f"  edge steps {written - lo - m.sum():>10,} - {written - lo:>10,}: {len(hit):4d} of {len(eps):5d} episodes ({100 * len(hit) / max(len(eps), 1):.2f}%)")
        recent = obs[age < 100_000]
        print("actor std on the newest 100k replay states (median per action dim):", [round(float(v), 3) for v in np.median(policy(recent)[1], 0)])
        print(f"critic C(s, pi(s)): illustrations {critic(ex).mean():.3f}, newest replay {critic(recent[:20_000]).mean():.3f}", end="")
        g = obs[grasped]
        if len(g):
            near = g[[int(np.argmin(np.linalg.norm(g - e, axis=1))) for e in ex]]
            d = np.linalg.norm(near - ex, axis=1)
            print(f", collected grasps {critic(g[:20_000]).mean():.3f} ({len(g):,} states), the collected grasp nearest each illustration {critic(near).mean():.3f} (L2 distance to it: median {np.median(d):.2f})")
            gaps = [np.sort(np.linalg.norm(ex - e, axis=1))[1] for e in ex]
            print(f"  for scale: an illustration's nearest other illustration, median L2 {np.median(gaps):.2f}")
        else:
            print(", no collected grasps")
    if args.held_out:
        _, other = load(args.held_out + "/learner.safetensors", args.edge)
        held_out(critic, ex, other["examples"].reshape(-1, OBS))


if __name__ == "__main__":
    main()
