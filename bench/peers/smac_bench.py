#!/usr/bin/env python3
"""Run SMAC3's HPO facade on the peer benchmark problems; write JSON lines.

One line per (problem, seed):
  problem, seed, optimizer, smac_version, rf, n_trials, known_min,
  costs[i]        cost of evaluation i (in evaluation order),
  best_so_far[i]  min(costs[:i+1]),
  eval_wall_s[i]  seconds since the run started when evaluation i finished,
  origin[i]       how SMAC proposed config i (init / local / acq_random / random / fallback),
  wall_s          total wall time of the run, objective_s time spent inside the objective,
  loadavg_1m_end  1-minute load average at the end (wall times need a quiet machine),
  best, incumbent SMAC's final incumbent (equals the best config: objectives are deterministic).

The space is loaded from spaces/<problem>.json (the file the Rust side reads),
and checked against problems.py.  Example:
  python smac_bench.py --problem all --seeds 0-9 --out results/smac_sklearn.jsonl
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
import warnings
from importlib.metadata import version

# SMAC3 is only reproducible for a fixed string-hash seed: its local search
# collects start points in a set() of Configurations, whose iteration order
# follows PYTHONHASHSEED.  Re-exec with a fixed one before importing anything.
if os.environ.get("PYTHONHASHSEED") != "0":
    os.environ["PYTHONHASHSEED"] = "0"
    os.execv(sys.executable, [sys.executable, *sys.argv])

from ConfigSpace import ConfigurationSpace  # noqa: E402
from smac import HyperparameterOptimizationFacade as HPO  # noqa: E402
from smac import Scenario  # noqa: E402

import problems  # noqa: E402


def parse_seeds(text: str) -> list[int]:
    """'0-9' or '0,3,7' or a mix: '0-4,10'."""
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def origin_code(cfg) -> str:
    """init: initial design; local: acquisition local search; acq_random: acquisition
    (sorted) random search; random: interleaved random config (random design, p=0.2);
    fallback: random config because 16 challengers in a row were already evaluated."""
    o = (cfg.origin or "").lower()
    for key, code in (("initial design", "init"), ("local search", "local"),
                      ("maximizer: random search", "acq_random"), ("max retries", "fallback"),
                      ("random", "random")):
        if key in o:
            return code
    return o or "unknown"


def make_pyrfr_model(scenario: Scenario):
    """SMAC <= 2.3's HPO surrogate (pyrfr) with the 2.4 facade's exact settings."""
    from smac.model.random_forest.pyrfr.random_forest_pyrfr import PyrfrRandomForest
    return PyrfrRandomForest(scenario.configspace, n_trees=10, ratio_features=1.0, min_samples_split=2,
                             min_samples_leaf=1, max_depth=2**20, bootstrapping=True, log_y=True,
                             instance_features=scenario.instance_features, seed=scenario.seed)


def run_one(problem: str, seed: int, n_trials: int, rf: str) -> dict:
    space = ConfigurationSpace.from_json(problems.space_path(problem))
    code_space, objective, known_min = problems.get(problem)
    if space != code_space:
        sys.exit(f"spaces/{problem}.json differs from problems.py; rerun `python problems.py --write`")

    costs, stamps, origins = [], [], []
    obj_time = 0.0

    def target(config, seed: int = 0) -> float:
        nonlocal obj_time
        t = time.perf_counter()
        c = float(objective(config))
        obj_time += time.perf_counter() - t
        costs.append(c)
        stamps.append(time.perf_counter() - t0)
        origins.append(origin_code(config))
        return c

    with tempfile.TemporaryDirectory() as out_dir:
        # deterministic=True: each config is evaluated once (no re-runs with other seeds).
        scenario = Scenario(space, deterministic=True, n_trials=n_trials, seed=seed,
                            output_directory=out_dir, name=f"{problem}-{seed}")
        kwargs = {"model": make_pyrfr_model(scenario)} if rf == "pyrfr" else {}
        t0 = time.perf_counter()
        smac = HPO(scenario, target, overwrite=True, logging_level=logging.ERROR, **kwargs)
        incumbent = smac.optimize()
        wall = time.perf_counter() - t0

    best, bsf = float("inf"), []
    for c in costs:
        best = min(best, c)
        bsf.append(best)
    return {
        "problem": problem, "seed": seed, "optimizer": "smac3-hpo", "smac_version": version("smac"),
        "rf": rf, "n_trials": n_trials, "known_min": known_min, "costs": costs, "best_so_far": bsf,
        "eval_wall_s": [round(s, 4) for s in stamps], "origin": origins, "wall_s": round(wall, 3),
        "objective_s": round(obj_time, 4), "best": best,
        "loadavg_1m_end": round(os.getloadavg()[0], 2),  # wall times are only comparable on a quiet machine
        "incumbent": {k: problems._plain(v) for k, v in dict(incumbent).items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problem", action="append", required=True,
                    help=f"one of {', '.join(problems.PROBLEMS)} or 'all'; repeatable")
    ap.add_argument("--seeds", default="0-9", help="seed list, e.g. 0-9 or 0,1,5 (default 0-9)")
    ap.add_argument("--n-trials", type=int, default=50)
    ap.add_argument("--rf", choices=["sklearn", "pyrfr"], default="sklearn",
                    help="surrogate forest: sklearn = smac 2.4 facade default; pyrfr = SMAC <=2.3 / 1.x")
    ap.add_argument("--out", help="append JSON lines here (default: stdout)")
    a = ap.parse_args()
    names = list(problems.PROBLEMS) if "all" in a.problem else a.problem
    for n in names:
        if n not in problems.PROBLEMS:
            ap.error(f"unknown problem {n!r}")
    warnings.filterwarnings("ignore")
    sink = open(a.out, "a") if a.out else sys.stdout
    for name in names:
        for seed in parse_seeds(a.seeds):
            rec = run_one(name, seed, a.n_trials, a.rf)
            sink.write(json.dumps(rec) + "\n")
            sink.flush()
            print(f"{name} seed={seed} rf={a.rf} best={rec['best']:.6g} wall={rec['wall_s']:.1f}s",
                  file=sys.stderr)


if __name__ == "__main__":
    main()
