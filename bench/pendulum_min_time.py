# Minimum-time swing-up of pendulum-swingup (RK4, 10 substeps per 0.05 s, |u| <= 10, from
# θ = 3.1, ω = 0): the fewest steps k with x_k inside max(|θ|, |ω|) <= 0.1. Bang-bang controls
# with up to three switches (integer steps) seed an L-BFGS-B polish over all k controls.
# The dynamics are first checked against our simulator: a random-input trajectory from
# `mpcfolio data generate` is replayed through this integrator.
# Usage: python3 bench/pendulum_min_time.py [BIN]   (BIN: target/release/mpcfolio)
import itertools
import subprocess
import sys
import tempfile
import numpy as np
from scipy.optimize import minimize
g, m, l, b, dt = 9.8, 1.0, 1.0, 0.1, 0.05
def f(x, u):
    return np.array([x[1], (u - b * x[1]) / (m * l * l) + g * np.sin(x[0]) / l])
def step(x, u):
    h = dt / 10
    for _ in range(10):
        k1 = f(x, u); k2 = f(x + h / 2 * k1, u); k3 = f(x + h / 2 * k2, u); k4 = f(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
def final(us):
    x = np.array([3.1, 0.0])
    for u in us: x = step(x, u)
    return x
binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/mpcfolio"
with tempfile.TemporaryDirectory() as tmp:
    path = f"{tmp}/pendulum.npz"
    subprocess.run([binary, "data", "generate", "--benchmark", "pendulum-swingup", "--trajs", "1",
                    "--steps", "100", "--seed", "3", "-o", path], check=True, capture_output=True)
    data = np.load(path)
    xs, us = data["states"], data["controls"]
    x, worst = xs[0], 0.0
    for t in range(len(xs) - 1):
        x = step(x, us[t, 0])
        worst = max(worst, np.max(np.abs(x - xs[t + 1])))
    print(f"replayed {len(xs) - 1} steps of our simulator: max state difference {worst:.2e}")
    assert worst < 1e-9, "these dynamics are not the benchmark's"
for k in range(22, 28):
    cands = []
    for sign in (-1.0, 1.0):
        for n in (1, 2, 3):
            for sw in itertools.combinations(range(1, k), n):
                us = np.full(k, sign * 10.0)
                for s in sw: us[s:] *= -1
                cands.append((np.max(np.abs(final(us))), us))
    cands.sort(key=lambda c: c[0])
    best = cands[0][0]
    for _, u0 in cands[:8]:
        r = minimize(lambda us: np.sum(final(us) ** 2), u0, method="L-BFGS-B", bounds=[(-10, 10)] * k)
        best = min(best, np.max(np.abs(final(r.x))))
    print(k, f"{k * dt:.2f} s", "min max|x_k| =", round(best, 4), "reachable" if best <= 0.1 else "not reached", flush=True)
