#!/usr/bin/env python3
"""Measure SMAC3's per-iteration overhead (time inside ask() + tell(), objective excluded).

Runs the HPO facade through its ask/tell interface on a problem's space
(default: the 28-hyperparameter `autoselect`) with that problem's cheap
synthetic objective for --warm trials, then times the next --measure asks and
tells one by one, and prints one JSON object (and appends it to --out).

By default the facade runs with its default settings, including the config
selector's retrain_after=8: the forest is refit and the acquisition function
maximised only on every 8th ask, the other asks pop the next challenger from
that list.  So the median ask is cheap and the mean is the amortised cost;
--retrain-after 1 refits + re-maximises on every ask (the cost of one full BO
step).  The scenario's n_trials is warm + measure, which also sets the initial
design size: min(10 * #hyperparameters, 0.25 * n_trials).
"""
from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import tempfile
import time
import warnings

# Fixed string-hash seed for reproducibility (see smac_bench.py).
if os.environ.get("PYTHONHASHSEED") != "0":
    os.environ["PYTHONHASHSEED"] = "0"
    os.execv(sys.executable, [sys.executable, *sys.argv])

from importlib.metadata import version  # noqa: E402

from ConfigSpace import ConfigurationSpace  # noqa: E402
from smac import HyperparameterOptimizationFacade as HPO  # noqa: E402
from smac import Scenario  # noqa: E402
from smac.runhistory.dataclasses import TrialValue  # noqa: E402

import problems  # noqa: E402
from smac_bench import make_pyrfr_model  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problem", default="autoselect", choices=list(problems.PROBLEMS))
    ap.add_argument("--warm", type=int, default=100, help="trials observed before timing (default 100)")
    ap.add_argument("--measure", type=int, default=20, help="timed asks (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rf", choices=["sklearn", "pyrfr"], default="sklearn")
    ap.add_argument("--retrain-after", type=int, default=8, help="config selector retrain_after (facade default 8)")
    ap.add_argument("--out", help="also append the JSON line to this file")
    a = ap.parse_args()
    warnings.filterwarnings("ignore")

    load0 = round(os.getloadavg()[0], 2)
    space = ConfigurationSpace.from_json(problems.space_path(a.problem))
    _, objective, _ = problems.get(a.problem)
    n_hps = len(list(space.values()))

    with tempfile.TemporaryDirectory() as out_dir:
        scenario = Scenario(space, deterministic=True, n_trials=a.warm + a.measure, seed=a.seed,
                            output_directory=out_dir)
        kwargs = {"model": make_pyrfr_model(scenario)} if a.rf == "pyrfr" else {}
        smac = HPO(scenario, lambda config, seed=0: objective(config), overwrite=True, logging_level=logging.ERROR,
                   config_selector=HPO.get_config_selector(scenario, retrain_after=a.retrain_after), **kwargs)

        def step():
            """One BO iteration; returns (ask seconds, tell seconds)."""
            t = time.perf_counter()
            info = smac.ask()
            t_ask = time.perf_counter() - t
            origins.append(info.config.origin or "")
            cost = float(objective(info.config))          # not timed
            t = time.perf_counter()
            smac.tell(info, TrialValue(cost=cost))
            return t_ask, time.perf_counter() - t

        origins: list[str] = []
        t0 = time.perf_counter()
        warm = [step() for _ in range(a.warm)]
        warm_wall = time.perf_counter() - t0
        timed = [step() for _ in range(a.measure)]
        n_init = sum("initial design" in o.lower() for o in origins)

    ask = [t for t, _ in timed]
    both = [t + u for t, u in timed]
    rec = {
        "problem": a.problem, "n_hyperparameters": n_hps, "smac_version": version("smac"), "rf": a.rf,
        "retrain_after": a.retrain_after, "seed": a.seed, "n_observed": a.warm, "n_measured": a.measure,
        "n_initial_design": n_init,
        "median_ask_s": statistics.median(ask), "mean_ask_s": statistics.fmean(ask),
        "median_ask_tell_s": statistics.median(both), "mean_ask_tell_s": statistics.fmean(both),
        "max_ask_s": max(ask), "loadavg_1m": [load0, round(os.getloadavg()[0], 2)],  # start, end
        "warm_phase_wall_s": round(warm_wall, 3),
        "warm_mean_ask_tell_s": statistics.fmean(t + u for t, u in warm),
        "ask_s": [round(t, 5) for t in ask], "tell_s": [round(u, 5) for _, u in timed],
    }
    line = json.dumps(rec)
    print(line)
    if a.out:
        with open(a.out, "a") as f:
            f.write(line + "\n")


if __name__ == "__main__":
    main()
