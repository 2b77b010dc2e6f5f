"""Writes reacher-at-target.jsonl: Reacher-v5 states (qpos then qvel, 8 values) with the
fingertip within 1.5 cm of the target and the arm nearly at rest, for `illustration_states` in
reacher-tip.toml. Targets are drawn as Reacher-v5 draws them (uniform in the 0.2-radius disk);
the fingertip a point uniform in the 1.5 cm disk around it, the joint angles from the two-link
inverse kinematics (link lengths 0.1 and 0.11, the model's), elbow up or down at random; joint
velocities uniform in ±0.5 rad/s (the target's are 0, as Reacher-v5 keeps them). Not exact
zeros: a classifier could tell states with exactly zero offset and velocity from any the arm
reaches. Deterministic: `python make_reacher_states.py`.
"""

import json
import math
import random

L1, L2 = 0.1, 0.11
rng = random.Random(0)
rows = []
while len(rows) < 200:
    tx, ty = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)
    if math.hypot(tx, ty) >= 0.2:
        continue
    a, d = rng.uniform(0, 2 * math.pi), 0.015 * math.sqrt(rng.random())
    px, py = tx + d * math.cos(a), ty + d * math.sin(a)
    r = math.hypot(px, py)
    if r >= L1 + L2 - 1e-3 or r <= abs(L2 - L1) + 1e-3:
        continue
    c = (r * r - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    q1 = math.acos(max(-1.0, min(1.0, c))) * rng.choice([-1.0, 1.0])
    q0 = math.atan2(py, px) - math.atan2(L2 * math.sin(q1), L1 + L2 * math.cos(q1))
    w0, w1 = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
    rows.append([q0, q1, tx, ty, w0, w1, 0.0, 0.0])
with open("reacher-at-target.jsonl", "w") as f:
    for row in rows:
        f.write(json.dumps(row) + "\n")
