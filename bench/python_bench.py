#!/usr/bin/env python3
"""The Python package's overheads, each side by side with its peer in the same run:

1. `Model.predict` on 1,000 states against the same Rust call timed inside Rust;
2. the Gymnasium Hopper's steps per second against `gymnasium.make("Hopper-v4")` (the official
   MuJoCo bindings; the same model file and frame skip 4), random actions, no early
   termination on either side;
3. `make_vec("HalfCheetah", 8)` against one HalfCheetah environment, in environment steps per
   second.

Run in the package's venv with the peers installed:
    target/python-venv/bin/pip install "gymnasium[mujoco]"
    target/python-venv/bin/python bench/python_bench.py bench/results/python/bench.json
"""

import json
import sys
import tempfile
import time

import numpy as np

import mpcfolio


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def predict_overhead():
    data = mpcfolio.generate("cartpole-swingup", trajs=20, steps=60, seed=1)
    rows = []
    for cls in ("MLP", "ARX"):
        run = mpcfolio.tune_model(data, iters=1, models=[cls], portfolio="none", jobs=1,
                                  out=tempfile.mkdtemp())
        model = run.model
        rng = np.random.default_rng(0)
        x = rng.normal(size=(1000, model.state_dim))
        u = rng.normal(size=(1000, 1))
        calls = 200 if cls == "MLP" else 2000
        buf = model.predict(x, u)

        # Each result is dropped before the next call, as in a control loop (a list of 2,000
        # results would time 784 MB of fresh pages, not the call).
        def per_call(call):
            t = time.perf_counter()
            for _ in range(calls):
                call()
            return (time.perf_counter() - t) / calls

        # This machine's speed drifts from second to second: the four are timed in turns,
        # eleven rounds, and each ratio is the median over rounds of the same round's ratio.
        rounds = []
        for _ in range(11):
            rust = model._time_predict(x, u, calls)
            rounds.append((rust, per_call(lambda: model.predict(x, u)),
                           per_call(lambda: model.predict(x, u, out=buf)),
                           per_call(lambda: model.predict(x, u, check_finite=False))))
        rust = float(np.median([r[0] for r in rounds]))
        ratio = lambda k: float(np.median([r[k] / r[0] for r in rounds]))
        rows.append({"class": cls, "config": model.config, "rust_s": rust,
                     "python_s": float(np.median([r[1] for r in rounds])),
                     "overhead_percent": 100 * (ratio(1) - 1),
                     "overhead_percent_with_out": 100 * (ratio(2) - 1),
                     "overhead_percent_unchecked": 100 * (ratio(3) - 1)})
    return rows


def steps_per_second(env, steps, seed=0):
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    actions = rng.uniform(env.action_space.low, env.action_space.high,
                          size=(steps,) + env.action_space.shape)
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def hopper():
    import gymnasium

    ours = mpcfolio.gym.make("Hopper")
    theirs = gymnasium.make("Hopper-v4", terminate_when_unhealthy=False).unwrapped
    rates = {"mpcfolio": [], "gymnasium": []}
    for _ in range(3):
        rates["mpcfolio"].append(steps_per_second(ours, 20000))
        rates["gymnasium"].append(steps_per_second(theirs, 20000))
    best = {k: max(v) for k, v in rates.items()}
    return {"steps_per_s": best, "ratio": best["mpcfolio"] / best["gymnasium"],
            "gymnasium": gymnasium.__version__, "frame_skip": theirs.frame_skip}


def vector(n=8, steps=16000, rounds=5):
    """Single and vectorised rates measured alternately, `rounds` times (this machine's speed
    drifts between seconds): the median of the per-round ratios."""
    single = mpcfolio.gym.make("HalfCheetah")
    vec = mpcfolio.gym.make_vec("HalfCheetah", n)
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(rounds):
        single_rate = steps_per_second(single, steps)
        vec.reset(seed=0)
        actions = rng.uniform(-1, 1, size=(steps // n,) + vec.action_space.shape)
        t = time.perf_counter()
        for a in actions:
            vec.step(a)
        vec_rate = len(actions) * n / (time.perf_counter() - t)
        rows.append((single_rate, vec_rate, vec_rate / single_rate))
    ratios = sorted(r for _, _, r in rows)
    return {"rounds": rows, "n": n, "threads": vec._vec.threads,
            "median_ratio": ratios[len(ratios) // 2]}


def main():
    out = {"predict": predict_overhead(), "vector": vector()}
    try:
        out["hopper"] = hopper()
    except Exception as e:  # the peer is optional
        out["hopper"] = {"error": repr(e)}
    text = json.dumps(out, indent=1, default=str)
    if len(sys.argv) > 1:
        with open(sys.argv[1], "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
