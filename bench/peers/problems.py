"""Benchmark problems shared by the SMAC3 peer scripts and the Rust side.

Each problem is a ConfigSpace space plus a deterministic objective (to be
minimised) with a known minimum.  The exact formulas are repeated in
README.md so that the Rust side can re-implement them; the space files in
spaces/<problem>.json are written from the spaces below with ConfigSpace's
own JSON writer (`python problems.py --write`).

Run `python problems.py --check` to verify each objective at its known
optimum and that the space files on disk match the code.
"""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from ConfigSpace import (
    AndConjunction,
    Categorical,
    ConfigurationSpace,
    EqualsCondition,
    Float,
    InCondition,
    Integer,
)

HERE = Path(__file__).resolve().parent
SPACES_DIR = HERE / "spaces"
VECTORS_DIR = HERE / "vectors"


# --------------------------------------------------------------------------
# branin: x1 in [-5, 10], x2 in [0, 15]; min 0.397887 at (-pi, 12.275),
# (pi, 2.275), (9.42478, 2.475).
# --------------------------------------------------------------------------
def branin_space() -> ConfigurationSpace:
    cs = ConfigurationSpace(name="branin")
    cs.add([Float("x1", (-5.0, 10.0), default=2.5), Float("x2", (0.0, 15.0), default=7.5)])
    return cs


def branin(cfg) -> float:
    x1, x2 = cfg["x1"], cfg["x2"]
    a, b, c = 1.0, 5.1 / (4.0 * math.pi**2), 5.0 / math.pi
    r, s, t = 6.0, 10.0, 1.0 / (8.0 * math.pi)
    return a * (x2 - b * x1**2 + c * x1 - r) ** 2 + s * (1.0 - t) * math.cos(x1) + s


# --------------------------------------------------------------------------
# hartmann6: x in [0, 1]^6; min -3.32237 at
# (0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573).
# Used as is (negative costs): SMAC's log-scaled encoder min-max normalises
# before the log, see README.md.
# --------------------------------------------------------------------------
H6_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
H6_A = np.array([
    [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
    [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
    [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
    [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
])
H6_P = 1e-4 * np.array([
    [1312, 1696, 5569, 124, 8283, 5886],
    [2329, 4135, 8307, 3736, 1004, 9991],
    [2348, 1451, 3522, 2883, 3047, 6650],
    [4047, 8828, 8732, 5743, 1091, 381],
])


def hartmann6_space() -> ConfigurationSpace:
    cs = ConfigurationSpace(name="hartmann6")
    cs.add([Float(f"x{i}", (0.0, 1.0), default=0.5) for i in range(6)])
    return cs


def hartmann6(cfg) -> float:
    x = np.array([cfg[f"x{i}"] for i in range(6)])
    inner = np.sum(H6_A * (x - H6_P) ** 2, axis=1)
    return float(-np.sum(H6_ALPHA * np.exp(-inner)))


# --------------------------------------------------------------------------
# mixed10: 6 floats (one log-scale), 2 ints (one log-scale), 2 categoricals.
#   u = ((x0-1)/5, (x1+2)/5, (x2-0.5)/5, (x3-3)/5, (x4+1.5)/5, (log10(x5)+1)/2)
#   f = sum_i u_i^2 + sum_{i<5} (u_{i+1} - u_i^2)^2      (sphere + Rosenbrock-like chain)
#     + ((n0-7)/13)^2 + ((log2(n1)-6)/4)^2
#     + C0[c0] + C1[c1]
# Scaled so that floats, ints and categoricals all matter (each term O(1)).
# min 0 at x=(1,-2,0.5,3,-1.5,0.1), n0=7, n1=64, c0="b", c1="blue".
# --------------------------------------------------------------------------
MIX_SHIFT = [1.0, -2.0, 0.5, 3.0, -1.5]
MIX_C0 = {"a": 0.5, "b": 0.0, "c": 1.0}
MIX_C1 = {"red": 1.5, "green": 0.75, "blue": 0.0, "yellow": 0.25}


def mixed10_space() -> ConfigurationSpace:
    cs = ConfigurationSpace(name="mixed10")
    cs.add([Float(f"x{i}", (-5.0, 5.0), default=0.0) for i in range(5)])
    cs.add([
        Float("x5", (1e-3, 10.0), default=1.0, log=True),
        Integer("n0", (1, 20), default=10),
        Integer("n1", (1, 1024), default=32, log=True),
        Categorical("c0", ["a", "b", "c"], default="a"),
        Categorical("c1", ["red", "green", "blue", "yellow"], default="red"),
    ])
    return cs


def mixed10(cfg) -> float:
    u = [(cfg[f"x{i}"] - MIX_SHIFT[i]) / 5.0 for i in range(5)] + [(math.log10(cfg["x5"]) + 1.0) / 2.0]
    f = sum(v * v for v in u) + sum((u[i + 1] - u[i] ** 2) ** 2 for i in range(5))
    f += ((cfg["n0"] - 7) / 13.0) ** 2 + ((math.log2(cfg["n1"]) - 6.0) / 4.0) ** 2
    return f + MIX_C0[cfg["c0"]] + MIX_C1[cfg["c1"]]


# --------------------------------------------------------------------------
# autoselect: the shape of AutoMPC's AutoSelect space (28 hyperparameters):
# categorical `model` over MLP / ARX / Koopman / SINDy / ApproximateGP, each
# class's space prefixed "<Class>:" and active iff model == <Class>.  Built
# with ConfigSpace.add_configuration_space, which (ConfigSpace 1.2) adds
# `model == Class` only to each sub-space's root hyperparameters and keeps the
# inner conditions as they are (a child is active iff its parent is active and
# its condition holds), so the JSON has 16 EQ + 11 IN conditions, no
# conjunctions.  Ranges/defaults follow
# AutoMPC (booleans as the strings "true"/"false"; single-choice
# poly_cross_terms / trig_interaction as in AutoMPC's allow_cross_terms=False).
# Objective: see autoselect() and README.md; global min 0.0 in the MLP branch.
# --------------------------------------------------------------------------
AS_MODELS = ["MLP", "ARX", "Koopman", "SINDy", "ApproximateGP"]
TF = ["true", "false"]


def _mlp_space() -> ConfigurationSpace:
    cs = ConfigurationSpace()
    nl = Categorical("nonlintype", ["relu", "tanh", "sigmoid", "selu"], default="relu")
    nh = Categorical("n_hidden_layers", ["1", "2", "3", "4"], default="2")
    bn = Categorical("batchnorm", ["false", "true"], default="false")
    hs = [Integer(f"hidden_size_{k}", (16, 256), default=128) for k in range(1, 5)]
    lr = Float("lr", (1e-5, 1.0), default=1e-3, log=True)
    cs.add([nl, nh, bn, *hs, lr])
    cs.add([
        InCondition(hs[1], nh, ["2", "3", "4"]),
        InCondition(hs[2], nh, ["3", "4"]),
        InCondition(hs[3], nh, ["4"]),
    ])
    return cs


def _arx_space() -> ConfigurationSpace:
    cs = ConfigurationSpace()
    cs.add(Integer("history", (1, 10), default=4))
    return cs


def _koopman_space() -> ConfigurationSpace:
    cs = ConfigurationSpace()
    method = Categorical("method", ["lstsq", "lasso", "stable"], default="lstsq")
    alpha = Float("lasso_alpha", (1e-10, 1e2), default=1.0, log=True)
    pb = Categorical("poly_basis", TF, default="false")
    pd = Integer("poly_degree", (2, 8), default=3)
    pc = Categorical("poly_cross_terms", ["false"], default="false")
    tb = Categorical("trig_basis", TF, default="false")
    tf = Integer("trig_freq", (1, 8), default=1)
    ti = Categorical("trig_interaction", ["false"], default="false")
    cs.add([method, pb, pd, tb, tf, pc, ti, alpha])
    cs.add([
        InCondition(pd, pb, ["true"]),
        InCondition(tf, tb, ["true"]),
        InCondition(alpha, method, ["lasso"]),
        InCondition(pc, pb, ["true"]),
        InCondition(ti, tb, ["true"]),
    ])
    return cs


def _sindy_space() -> ConfigurationSpace:
    # AutoMPC's SINDy: poly_cross_terms is NOT conditioned on poly_basis (as in the reference).
    cs = ConfigurationSpace()
    thr = Float("threshold", (1e-5, 10.0), default=1e-2, log=True)
    pb = Categorical("poly_basis", TF, default="false")
    pd = Integer("poly_degree", (2, 8), default=3)
    tb = Categorical("trig_basis", TF, default="false")
    tf = Integer("trig_freq", (1, 8), default=1)
    ti = Categorical("trig_interaction", ["false"], default="false")
    pc = Categorical("poly_cross_terms", ["false"], default="false")
    tm = Categorical("time_mode", ["discrete", "continuous"], default="discrete")
    cs.add([thr, pb, pd, tb, tf, ti, pc, tm])
    cs.add([InCondition(pd, pb, ["true"]), InCondition(tf, tb, ["true"]), InCondition(ti, tb, ["true"])])
    return cs


def _gp_space() -> ConfigurationSpace:
    cs = ConfigurationSpace()
    cs.add([Integer("induce_count", (50, 200), default=100), Float("learning_rate", (1e-5, 10.0), default=0.1)])
    return cs


def autoselect_space() -> ConfigurationSpace:
    cs = ConfigurationSpace(name="autoselect")
    model = Categorical("model", AS_MODELS, default="MLP")
    cs.add(model)
    subs = {"MLP": _mlp_space, "ARX": _arx_space, "Koopman": _koopman_space,
            "SINDy": _sindy_space, "ApproximateGP": _gp_space}
    for name in AS_MODELS:
        cs.add_configuration_space(prefix=name, configuration_space=subs[name](), delimiter=":",
                                   parent_hyperparameter={"parent": model, "value": name})
    assert len(list(cs.values())) == 28
    return cs


AS_MLP_LAYER = {1: 0.40, 2: 0.15, 3: 0.00, 4: 0.10}
AS_MLP_TARGET = [200, 120, 64, 32]
AS_MLP_NONLIN = {"tanh": 0.0, "relu": 0.05, "selu": 0.10, "sigmoid": 0.20}
AS_MLP_BN = {"false": 0.0, "true": 0.05}
AS_KOOP_METHOD = {"lstsq": 0.20, "lasso": 0.00, "stable": 0.10}
AS_SINDY_TIME = {"discrete": 0.0, "continuous": 0.10}


def autoselect(cfg) -> float:
    m = cfg["model"]
    g = lambda k: cfg[f"{m}:{k}"]  # noqa: E731  (prefixed child lookup)
    if m == "MLP":   # min 0.00 at 3 layers [200,120,64], tanh, lr=10^-2.5, no batchnorm
        L = int(g("n_hidden_layers"))
        f = AS_MLP_LAYER[L]
        f += sum(((g(f"hidden_size_{k}") - AS_MLP_TARGET[k - 1]) / 120.0) ** 2 for k in range(1, L + 1))
        f += AS_MLP_NONLIN[g("nonlintype")] + 0.05 * (math.log10(g("lr")) + 2.5) ** 2
        return f + AS_MLP_BN[g("batchnorm")]
    if m == "ARX":   # min 1.00 at history 4
        return 1.0 + ((g("history") - 4) / 3.0) ** 2
    if m == "Koopman":  # min 0.30 at lasso, alpha 1e-3, poly degree 4, no trig
        f = 0.30 + AS_KOOP_METHOD[g("method")]
        if g("method") == "lasso":
            f += 0.02 * (math.log10(g("lasso_alpha")) + 3.0) ** 2
        f += ((g("poly_degree") - 4) / 4.0) ** 2 if g("poly_basis") == "true" else 0.10
        f += (0.05 + ((g("trig_freq") - 2) / 4.0) ** 2) if g("trig_basis") == "true" else 0.0
        return f
    if m == "SINDy":  # min 0.50 at discrete, threshold 1e-2, poly degree 3, trig freq 1
        f = 0.50 + AS_SINDY_TIME[g("time_mode")] + 0.05 * (math.log10(g("threshold")) + 2.0) ** 2
        f += ((g("poly_degree") - 3) / 4.0) ** 2 if g("poly_basis") == "true" else 0.10
        f += ((g("trig_freq") - 1) / 4.0) ** 2 if g("trig_basis") == "true" else 0.05
        return f
    if m == "ApproximateGP":  # min 0.80 at induce_count 120, learning_rate 0.5
        return 0.80 + ((g("induce_count") - 120) / 50.0) ** 2 + ((g("learning_rate") - 0.5) / 5.0) ** 2
    raise ValueError(m)


# --------------------------------------------------------------------------
PROBLEMS = {
    "branin": (branin_space, branin, 0.397887357729738),
    "hartmann6": (hartmann6_space, hartmann6, -3.32237),
    "mixed10": (mixed10_space, mixed10, 0.0),
    "autoselect": (autoselect_space, autoselect, 0.0),
}

# A known optimal configuration per problem (for --check and the test vectors).
OPTIMA = {
    "branin": {"x1": math.pi, "x2": 2.275},
    "hartmann6": dict(zip([f"x{i}" for i in range(6)],
                          [0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573])),
    "mixed10": {"x0": 1.0, "x1": -2.0, "x2": 0.5, "x3": 3.0, "x4": -1.5, "x5": 0.1,
                "n0": 7, "n1": 64, "c0": "b", "c1": "blue"},
    "autoselect": {"model": "MLP", "MLP:n_hidden_layers": "3", "MLP:hidden_size_1": 200,
                   "MLP:hidden_size_2": 120, "MLP:hidden_size_3": 64, "MLP:nonlintype": "tanh",
                   "MLP:lr": 10**-2.5, "MLP:batchnorm": "false"},
}


def space_path(name: str) -> Path:
    return SPACES_DIR / f"{name}.json"


def get(name: str):
    """(space, objective, known_min) for a problem name."""
    space_fn, obj, fmin = PROBLEMS[name]
    return space_fn(), obj, fmin


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def write_all() -> None:
    """Write spaces/<p>.json (ConfigSpace writer) and vectors/<p>.json (reference evaluations)."""
    SPACES_DIR.mkdir(exist_ok=True)
    VECTORS_DIR.mkdir(exist_ok=True)
    for name in PROBLEMS:
        cs, obj, fmin = get(name)
        cs.to_json(space_path(name), indent=2)
        # Test vectors for the Rust re-implementation: default, optimum, 20 seeded samples.
        cs.seed(12345)
        cfgs = [("default", cs.get_default_configuration()), ("optimum", OPTIMA[name])]
        cfgs += [(f"sample{i}", c) for i, c in enumerate(cs.sample_configuration(20))]
        rows = [{"label": lab, "config": {k: _plain(v) for k, v in dict(c).items()},
                 "value": obj(c)} for lab, c in cfgs]
        (VECTORS_DIR / f"{name}.json").write_text(json.dumps(
            {"problem": name, "known_min": fmin, "vectors": rows}, indent=1) + "\n")
        print(f"wrote {space_path(name).relative_to(HERE)} ({len(list(cs.values()))} hps) "
              f"and vectors/{name}.json")


def check_all() -> bool:
    ok = True
    for name in PROBLEMS:
        cs, obj, fmin = get(name)
        val = obj(OPTIMA[name])
        on_disk = ConfigurationSpace.from_json(space_path(name)) if space_path(name).exists() else None
        same = on_disk == cs
        good = abs(val - fmin) < 1e-4 and same
        ok &= good
        print(f"{name:11s} f(optimum)={val:+.6f} known={fmin:+.6f} space-file-matches={same} "
              f"{'OK' if good else 'FAIL'}")
    return ok


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", action="store_true", help="write spaces/*.json and vectors/*.json")
    ap.add_argument("--check", action="store_true", help="check optima and on-disk space files")
    a = ap.parse_args()
    if a.write:
        write_all()
    if a.check or not a.write:
        raise SystemExit(0 if check_all() else 1)
