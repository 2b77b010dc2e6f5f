"""Peer side of bench/update: RCE's update (rce.md) in JAX with the whole update under jax.jit,
the reference implementation's stack. Same architecture as ilg: actor obs->256->256->2A
(tanh-Gaussian, std = 1e-3 + softplus), twin classifier critics (obs+act)->256->256->1 with
targets, Adam 3e-4, batch 256 replay windows + 256 success examples, n = 10, max combinator.
With precision "bf16", every matrix product takes bf16 inputs and accumulates in f32
(`preferred_element_type=float32`), the same mixed precision as ilg's `learner.precision = "bf16"`;
weights, Adam and losses stay f32. Prints JSON lines: updates/s per (size, width, precision) and
one-observation actor latency."""
import json
import sys
import time

import jax
import jax.numpy as jnp

SECS = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
B, N_STEP, GAMMA, TAU, LR, ENT = 256, 10, 0.99, 0.005, 3e-4, 1e-4
BF16 = False


def glorot(key, i, o):
    lim = jnp.sqrt(6.0 / (i + o))
    return jax.random.uniform(key, (i, o), minval=-lim, maxval=lim)


def init_mlp(key, sizes):
    keys = jax.random.split(key, len(sizes) - 1)
    return [(glorot(k, i, o), jnp.zeros(o)) for k, i, o in zip(keys, sizes[:-1], sizes[1:])]


def dot(x, w):
    if BF16:
        return jnp.dot(x.astype(jnp.bfloat16), w.astype(jnp.bfloat16),
                       preferred_element_type=jnp.float32)
    return x @ w


def mlp(params, x):
    for w, b in params[:-1]:
        x = jax.nn.relu(dot(x, w) + b)
    w, b = params[-1]
    return dot(x, w) + b


def actor_sample(params, obs, key, ad):
    out = mlp(params, obs)
    mu, pre = out[:, :ad], out[:, ad:]
    std = 1e-3 + jax.nn.softplus(pre)
    eps = jax.random.normal(key, mu.shape)
    u = mu + std * eps
    a = jnp.tanh(u)
    logp = jnp.sum(-0.5 * eps**2 - jnp.log(std) - 0.5 * jnp.log(2 * jnp.pi)
                   - 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
    return a, logp


def adam_init(p):
    z = jax.tree_util.tree_map(jnp.zeros_like, p)
    return (z, z, 0)


def adam_step(p, g, st):
    m, v, t = st
    t = t + 1
    m = jax.tree_util.tree_map(lambda m, g: 0.9 * m + 0.1 * g, m, g)
    v = jax.tree_util.tree_map(lambda v, g: 0.999 * v + 0.001 * g * g, v, g)
    c1, c2 = 1 - 0.9**t, 1 - 0.999**t
    p = jax.tree_util.tree_map(lambda p, m, v: p - LR * (m / c1) / (jnp.sqrt(v / c2) + 1e-8), p, m, v)
    return p, (m, v, t)


def bce(z, y):
    return jnp.maximum(z, 0) - z * y + jnp.log1p(jnp.exp(-jnp.abs(z)))


def make_update(od, ad):
    def update(state, data, key):
        actor, critics, targets, a_opt, c_opt = state
        obs, act, nxt, examples = data
        k1, k2, k3, k4 = jax.random.split(key, 4)
        idx = jax.random.randint(k1, (B,), 0, obs.shape[0] - N_STEP)
        s, a, s1, sn = obs[idx], act[idx], nxt[idx], nxt[idx + N_STEP - 2]
        sx = examples[jax.random.randint(k2, (B,), 0, examples.shape[0])]
        acts, _ = actor_sample(actor, jnp.concatenate([s1, sn, sx]), k3, ad)
        a1, an, ax = acts[:B], acts[B:2 * B], acts[2 * B:]
        tin = jnp.concatenate([jnp.concatenate([s1, a1], 1), jnp.concatenate([sn, an], 1)])
        cs = []
        for t in targets:
            c = jax.nn.sigmoid(mlp(t, tin)[:, 0])
            cs.append(0.5 * (c[:B] + GAMMA**N_STEP * c[B:]))
        c = jnp.minimum(jnp.maximum(cs[0], cs[1]), 1 - 1e-6)
        w = c / (1 - c)
        y = jax.lax.stop_gradient(GAMMA * w / (GAMMA * w + 1))
        x = jnp.concatenate([jnp.concatenate([s, a], 1), jnp.concatenate([sx, ax], 1)])
        labels = jnp.concatenate([y, jnp.ones(B)])
        weights = jax.lax.stop_gradient(jnp.concatenate([1 + GAMMA * w, jnp.full(B, 1 - GAMMA)]))

        def critic_loss(cp):
            return 0.5 * sum(jnp.mean(weights * bce(mlp(p, x)[:, 0], labels)) for p in cp)

        g = jax.grad(critic_loss)(critics)
        critics, c_opt = adam_step(critics, g, c_opt)

        def actor_loss(ap):
            aa, lp = actor_sample(ap, s, k4, ad)
            xin = jnp.concatenate([s, aa], 1)
            v = jnp.maximum(*[jax.nn.sigmoid(mlp(p, xin)[:, 0]) for p in critics])
            return jnp.mean(ENT * lp - v)

        g = jax.grad(actor_loss)(actor)
        actor, a_opt = adam_step(actor, g, a_opt)
        targets = jax.tree_util.tree_map(lambda t, c: (1 - TAU) * t + TAU * c, targets, critics)
        return (actor, critics, targets, a_opt, c_opt)

    return jax.jit(update)


for od, ad, H, BF16 in [(od, ad, h, p) for od, ad in [(4, 2), (55, 7)] for h in [64, 256]
                        for p in [False, True]]:
    key = jax.random.PRNGKey(0)
    ks = jax.random.split(key, 8)
    actor = init_mlp(ks[0], [od, H, H, 2 * ad])
    critics = [init_mlp(ks[1], [od + ad, H, H, 1]), init_mlp(ks[2], [od + ad, H, H, 1])]
    state = (actor, critics, critics, adam_init(actor), adam_init(critics))
    data = (jax.random.uniform(ks[3], (20000, od)), jax.random.uniform(ks[4], (20000, ad)),
            jax.random.uniform(ks[5], (20000, od)), jax.random.uniform(ks[6], (10, od)))
    upd = make_update(od, ad)
    state = upd(state, data, ks[7])
    jax.block_until_ready(state)
    n, t0, k = 0, time.perf_counter(), ks[7]
    while time.perf_counter() - t0 < SECS:
        k, sub = jax.random.split(k)
        state = upd(state, data, sub)
        n += 1
        if n % 20 == 0:
            jax.block_until_ready(state)
    jax.block_until_ready(state)
    ups = n / (time.perf_counter() - t0)
    act = jax.jit(lambda p, o: jnp.tanh(mlp(p, o)[:, :ad]))
    o = jnp.zeros((1, od))
    act(state[0], o).block_until_ready()
    reps, t0 = 2000, time.perf_counter()
    for _ in range(reps):
        act(state[0], o).block_until_ready()
    lat = (time.perf_counter() - t0) / reps * 1e6
    print(json.dumps({"obs": od, "act": ad, "hidden": H, "precision": "bf16" if BF16 else "f32",
                      "rce_updates_per_s": ups, "actor_latency_us": lat}), flush=True)
