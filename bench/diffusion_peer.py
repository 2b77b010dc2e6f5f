"""The peer of bench/diffusion: one Diffusion Policy training step in JAX under jax.jit, the same
network as ilg's (Chi et al.'s 1-D U-Net: sinusoidal step embedding, Mish MLP, one FiLM linear
over [step features, observation condition], residual blocks of conv-GroupNorm-Mish, stride-2
down and transposed up convolutions, skip concatenation), the same data sizes and the same
step (DDPM noising at a random step, noise-prediction MSE, AdamW, EMA of the weights).

    python diffusion_peer.py SECONDS DIMS STEP_EMBED [lax|im2col]

Convolutions either by jax.lax.conv_general_dilated or as im2col matrix products.

Prints one JSON line: parameters and training steps per second (batch 128, horizon 8, 2 actions,
a condition of 2 observations of 4).
"""

import json
import math
import sys
import time

import jax
import jax.numpy as jnp

B, H, AD, COND, K, GROUPS = 128, 8, 2, 8, 5, 8


def uniform(key, shape, fan_in):
    bound = 1.0 / math.sqrt(max(fan_in, 1))
    return jax.random.uniform(key, shape, jnp.float32, -bound, bound)


def init(key, dims, d):
    keys = iter(jax.random.split(key, 1000))
    lin = lambda i, o: {"w": uniform(next(keys), (i, o), i), "b": uniform(next(keys), (o,), i)}
    conv = lambda ci, co, k: {"w": uniform(next(keys), (k, ci, co), ci * k), "b": uniform(next(keys), (co,), ci * k)}
    block = lambda ci, co: {"conv": conv(ci, co, K), "g": jnp.ones(co), "beta": jnp.zeros(co)}
    film_cols = [0]

    def res(ci, co):
        r = {"b1": block(ci, co), "b2": block(co, co), "film": film_cols[0], "cout": co}
        if ci != co:
            r["res"] = conv(ci, co, 1)
        film_cols[0] += 2 * co
        return r

    n = len(dims)
    p = {"step1": lin(d, 4 * d), "step2": lin(4 * d, d), "down": [], "up": []}
    for i in range(n):
        ci = AD if i == 0 else dims[i - 1]
        lvl = {"r1": res(ci, dims[i]), "r2": res(dims[i], dims[i])}
        if i + 1 < n:
            lvl["down"] = conv(dims[i], dims[i], 3)
        p["down"].append(lvl)
    p["mid"] = [res(dims[-1], dims[-1]), res(dims[-1], dims[-1])]
    for j in range(n - 1):
        d_in, d_out = dims[n - 2 - j], dims[n - 1 - j]
        p["up"].append({"r1": res(2 * d_out, d_in), "r2": res(d_in, d_in), "upw": conv(d_in, d_in, 4)})
    p["fin"] = block(dims[0], dims[0])
    p["out"] = conv(dims[0], AD, 1)
    p["film"] = lin(d + COND, film_cols[0])
    return p


def split(p):
    """Arrays (trained) and the static ints (FiLM offsets, widths) apart."""
    static = jax.tree_util.tree_map(lambda v: v if isinstance(v, int) else None, p)
    arrays = jax.tree_util.tree_map(lambda v: None if isinstance(v, int) else v, p)
    return arrays, static


def mish(x):
    return x * jnp.tanh(jax.nn.softplus(x))


CONV = "lax"  # or "im2col": the faster of the two is the peer (bench/diffusion runs both)


def taps(x, k, stride, pad, dilate=1):
    """im2col: (b, t_out, k * c) from x (b, t, c), for a convolution of k taps."""
    b, t, c = x.shape
    if dilate > 1:
        x = jnp.zeros((b, (t - 1) * dilate + 1, c), x.dtype).at[:, ::dilate].set(x)
    x = jnp.pad(x, ((0, 0), (pad, pad), (0, 0)))
    t_out = (x.shape[1] - k) // stride + 1
    return jnp.concatenate([x[:, j : j + stride * (t_out - 1) + 1 : stride] for j in range(k)], axis=2)


def conv1d(c, x, stride=1, pad=None):
    k, ci, co = c["w"].shape
    pad = (k - 1) // 2 if pad is None else pad
    if CONV == "im2col":
        return taps(x, k, stride, pad) @ c["w"].reshape(k * ci, co) + c["b"]
    y = jax.lax.conv_general_dilated(x, c["w"], (stride,), [(pad, pad)], dimension_numbers=("NWC", "WIO", "NWC"))
    return y + c["b"]


def conv_t(c, x):
    # Transposed convolution, kernel 4, stride 2, padding 1: dilate the input, pad k-1-p.
    k, ci, co = c["w"].shape
    if CONV == "im2col":
        return taps(x, k, 1, 2, dilate=2) @ c["w"][::-1].reshape(k * ci, co) + c["b"]
    y = jax.lax.conv_general_dilated(
        x, c["w"][::-1], (1,), [(2, 2)], lhs_dilation=(2,), dimension_numbers=("NWC", "WIO", "NWC")
    )
    return y + c["b"]


def group_norm(x, g, beta):
    b, t, c = x.shape
    xg = x.reshape(b, t, GROUPS, c // GROUPS)
    mean = xg.mean(axis=(1, 3), keepdims=True)
    var = xg.var(axis=(1, 3), keepdims=True)
    xg = (xg - mean) / jnp.sqrt(var + 1e-5)
    return xg.reshape(b, t, c) * g + beta


def block(bp, x):
    return mish(group_norm(conv1d(bp["conv"], x), bp["g"], bp["beta"]))


def res_fwd(r, s, x, film):
    co, at = s["cout"], s["film"]
    out = block(r["b1"], x)
    scale, bias = film[:, at : at + co], film[:, at + co : at + 2 * co]
    out = scale[:, None, :] * out + bias[:, None, :]
    out = block(r["b2"], out)
    return out + (conv1d(r["res"], x) if "res" in r else x)


def step_embedding(k, d):
    half = d // 2
    f = jnp.exp(-math.log(10000.0) * jnp.arange(half) / (half - 1))
    a = k[:, None] * f[None, :]
    return jnp.concatenate([jnp.sin(a), jnp.cos(a)], axis=1)


def forward(p, s, x, k, cond, d):
    e = step_embedding(k, d)
    e = mish(e @ p["step1"]["w"] + p["step1"]["b"]) @ p["step2"]["w"] + p["step2"]["b"]
    film = mish(jnp.concatenate([e, cond], axis=1)) @ p["film"]["w"] + p["film"]["b"]
    skips, cur = [], x
    for lp, ls in zip(p["down"], s["down"]):
        cur = res_fwd(lp["r1"], ls["r1"], cur, film)
        cur = res_fwd(lp["r2"], ls["r2"], cur, film)
        skips.append(cur)
        if "down" in lp:
            cur = conv1d(lp["down"], cur, stride=2, pad=1)
    for rp, rs in zip(p["mid"], s["mid"]):
        cur = res_fwd(rp, rs, cur, film)
    n = len(p["down"])
    for j, (lp, ls) in enumerate(zip(p["up"], s["up"])):
        cur = jnp.concatenate([cur, skips[n - 1 - j]], axis=2)
        cur = res_fwd(lp["r1"], ls["r1"], cur, film)
        cur = res_fwd(lp["r2"], ls["r2"], cur, film)
        cur = conv_t(lp["upw"], cur)
    return conv1d(p["out"], block(p["fin"], cur))


def main():
    global CONV
    secs, dims, d = float(sys.argv[1]), [int(v) for v in sys.argv[2].split(",")], int(sys.argv[3])
    CONV = sys.argv[4] if len(sys.argv) > 4 else "lax"
    params, static = split(init(jax.random.PRNGKey(0), dims, d))
    count = sum(int(v.size) for v in jax.tree_util.tree_leaves(params))
    # DDPM's squared-cosine schedule of 100 steps (ilg's Schedule::squaredcos_cap_v2).
    steps = 100
    f = lambda t: math.cos((t / steps + 0.008) / 1.008 * math.pi / 2) ** 2
    betas = jnp.array([min(1 - f(t + 1) / f(t), 0.999) for t in range(steps)], jnp.float32)
    abar = jnp.cumprod(1 - betas)
    lr, wd, b1, b2, eps_adam = 3e-4, 1e-4, 0.95, 0.999, 1e-8

    def loss_fn(p, x0, cond, key):
        k1, k2 = jax.random.split(key)
        ks = jax.random.randint(k1, (B,), 0, steps)
        eps = jax.random.normal(k2, x0.shape)
        a = abar[ks][:, None, None]
        xk = jnp.sqrt(a) * x0 + jnp.sqrt(1 - a) * eps
        pred = forward(p, static, xk, ks.astype(jnp.float32), cond, d)
        return jnp.mean((pred - eps) ** 2)

    @jax.jit
    def train_step(state, x0, cond, key):
        p, m, v, ema, t = state
        loss, g = jax.value_and_grad(loss_fn)(p, x0, cond, key)
        t = t + 1
        m = jax.tree_util.tree_map(lambda m, g: b1 * m + (1 - b1) * g, m, g)
        v = jax.tree_util.tree_map(lambda v, g: b2 * v + (1 - b2) * g * g, v, g)
        c1, c2 = 1 - b1**t, 1 - b2**t
        p = jax.tree_util.tree_map(lambda p, m, v: p * (1 - lr * wd) - lr * (m / c1) / (jnp.sqrt(v / c2) + eps_adam), p, m, v)
        decay = jnp.minimum(0.9999, 1 - (1 + t) ** -0.75)
        ema = jax.tree_util.tree_map(lambda e, p: decay * e + (1 - decay) * p, ema, p)
        return (p, m, v, ema, t), loss

    zeros = jax.tree_util.tree_map(jnp.zeros_like, params)
    state = (params, zeros, zeros, params, jnp.float32(0))
    key = jax.random.PRNGKey(1)
    x0 = jax.random.uniform(key, (B, H, AD), jnp.float32, -1, 1)
    cond = jax.random.uniform(key, (B, COND), jnp.float32, -1, 1)
    for _ in range(3):
        key, sub = jax.random.split(key)
        state, loss = train_step(state, x0, cond, sub)
    loss.block_until_ready()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < secs:
        key, sub = jax.random.split(key)
        state, loss = train_step(state, x0, cond, sub)
        loss.block_until_ready()
        n += 1
    dt = time.perf_counter() - t0
    print(json.dumps({"params": count, "steps_per_s": n / dt, "jax": jax.__version__, "conv": CONV}))


if __name__ == "__main__":
    main()
