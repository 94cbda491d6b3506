#!/usr/bin/env python3
"""The control portfolio's candidates judged apart from any learned model: each candidate of
portfolios/control/build/ is mapped with NumPy (weights × squared state scale, geometric mean
per role, over the target's squared scale; horizon in seconds) onto each build robot and
cart-pole, and run for one episode by `mpcfolio control eval` with the target's true dynamics as
the plan's model.

    python3 bench/control_mapping.py [--ranges capped|plain] [--floor STEPS] [--out CELLS.json]

--ranges: a state's scale is its data range capped at 2π (`capped`, the shipped rule, as the
build stores its members) or the plain range (`plain`, the first mapping's). --floor: a mapped
horizon has at least STEPS steps (the shipped rule: the space's default, 20; 0 keeps the
members' own seconds). Prints, per target, the held-out members' best and median score and how
many swing up (score < 10).
"""
import argparse, json, os, subprocess, tempfile
from concurrent.futures import ThreadPoolExecutor

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
BUILD = os.path.join(ROOT, "portfolios/control/build")
BIN = os.path.join(ROOT, "target/release/mpcfolio")
FALLBACK = {"goal-position": "free-position", "free-position": "goal-position",
            "goal-velocity": "free-velocity", "free-velocity": "goal-velocity"}
# Cart-pole is no build benchmark, so its roles are not in candidates.jsonl: these are the
# ones `roles()` reads from its task and data (the tune control log's warm-start mapping).
CARTPOLE_ROLES = ["goal-position", "goal-velocity", "goal-position", "free-velocity"]


def family(b):
    return "acrobot-urdf" if b.startswith("acrobot-urdf") else b


def load(path):
    d = np.load(path)
    meta = json.loads(str(d["meta"]))
    return dict(s=d["states"], u=d["controls"], names=meta["state_names"],
                unames=meta["control_names"], dt=meta["dt"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ranges", choices=["capped", "plain"], default="capped")
    ap.add_argument("--floor", type=int, default=20)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    cands = [json.loads(l) for l in open(os.path.join(BUILD, "candidates.jsonl"))]
    plan = json.load(open(os.path.join(BUILD, "control-plan.json")))
    info = {}
    for b in plan["benchmarks"]:
        info[b] = load(os.path.join(BUILD, "data", f"{b}.npz"))
        info[b]["roles"] = next(c["member"]["roles"] for c in cands if c["benchmark"] == b)
    tmp = tempfile.mkdtemp()
    cp = os.path.join(tmp, "cartpole.npz")
    subprocess.run([BIN, "data", "generate", "--benchmark", "cartpole-swingup", "--trajs", "100",
                    "--steps", "200", "--seed", "100", "-o", cp], check=True, capture_output=True)
    info["cartpole-swingup"] = load(cp)
    info["cartpole-swingup"]["roles"] = CARTPOLE_ROLES

    def ranges(b, rule):
        r = np.ptp(info[b]["s"], axis=0)
        r = np.where(r > 0, r, 1.0)
        return np.minimum(r, 2 * np.pi) if rule == "capped" else r

    gm = lambda v: float(np.exp(np.mean(np.log(v))))
    clamp = lambda v: float(np.clip(v, 1e-3, 1e4))

    def by_role(w, roles, targets):
        out = []
        for t in targets:
            v = [x for x, r in zip(w, roles) if r == t] or \
                [x for x, r in zip(w, roles) if r == FALLBACK[t]]
            if not v:
                return None
            out.append(gm(v))
        return np.array(out)

    def cell(job):
        c, t = job
        m, b = c["member"], c["benchmark"]
        # The build stores members normalised by the capped scale (portfolio version 2).
        k = (ranges(b, a.ranges) / ranges(b, "capped")) ** 2
        q = by_role(np.array(m["q"]) * k, m["roles"], info[t]["roles"])
        f = by_role(np.array(m["f"]) * k, m["roles"], info[t]["roles"])
        if q is None:
            return None
        r2 = ranges(t, a.ranges) ** 2
        ru = np.ptp(info[t]["u"], axis=0)
        h = max(int(np.clip(round(m["horizon_s"] / info[t]["dt"]), 5, 25)), a.floor)
        ctl = {"format": "mpcfolio-controller", "benchmark": t, "model": {"kind": "true-dynamics"},
               "cost": {"q": {n: clamp(v) for n, v in zip(info[t]["names"], q / r2)},
                        "f": {n: clamp(v) for n, v in zip(info[t]["names"], f / r2)},
                        "r": {n: clamp(gm(m["r"]) / x ** 2)
                              for n, x in zip(info[t]["unames"], ru)}},
               "optimizer": {"name": m["optimizer"], "config": dict(horizon=min(h, 25), **m["params"])},
               "seed": 0}
        p = os.path.join(tmp, f"{t}-{m['name'].replace('#', '_')}.json")
        json.dump(ctl, open(p, "w"))
        o = subprocess.run([BIN, "control", "eval", "--controller", p, "--json", "-o", p + ".npz"],
                           capture_output=True, text=True, check=True)
        return json.loads(o.stdout)["episodes"][0]["score"]

    targets = plan["benchmarks"] + ["cartpole-swingup"]
    jobs = [(c, t) for t in targets for c in cands]
    with ThreadPoolExecutor(2) as ex:
        scores = list(ex.map(cell, jobs))
    cells = {}
    for (c, t), s in zip(jobs, scores):
        cells.setdefault(t, {})[c["member"]["name"]] = s
    for t in targets:
        held = [cells[t][c["member"]["name"]] for c in cands
                if family(c["benchmark"]) != family(t)]
        held = [10.0 if s is None else s for s in held]
        print(f"{t}: held-out members best {min(held):.2f}, median {np.median(held):.2f}, "
              f"swing-ups {sum(s < 10 for s in held)} of {len(held)}")
    if a.out:
        json.dump(cells, open(a.out, "w"), indent=1)


if __name__ == "__main__":
    main()
