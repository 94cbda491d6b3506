#!/usr/bin/env python3
"""Write ConfigSpace fixtures for core/tests/configspace_compat.rs.

Each space is built with the real ConfigSpace package and written twice:
  <name>.json           the space, exactly as ConfigSpace serialises it
  <name>.expected.json  what ConfigSpace says about it: hyperparameter order, types, defaults,
                        parents, the default configuration and, for a few configurations, the
                        values, the active set and the get_array() vector (NaN written as null).

Run with ConfigSpace 1.x for the current format (spaces basic, conditional, autoselect) and with
ConfigSpace 0.6.x for the legacy format AutoMPC-era users have (space legacy_autompc):
    python -m venv /tmp/cs1 && /tmp/cs1/bin/pip install ConfigSpace
    /tmp/cs1/bin/python scripts/gen_configspace_fixtures.py
    python -m venv /tmp/cs06 && /tmp/cs06/bin/pip install "ConfigSpace==0.6.1" "numpy<2"
    /tmp/cs06/bin/python scripts/gen_configspace_fixtures.py
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import ConfigSpace
from ConfigSpace import ConfigurationSpace, Configuration
from ConfigSpace.conditions import (
    AndConjunction,
    EqualsCondition,
    GreaterThanCondition,
    InCondition,
    LessThanCondition,
    NotEqualsCondition,
    OrConjunction,
)
from ConfigSpace.forbidden import (
    ForbiddenAndConjunction,
    ForbiddenEqualsClause,
    ForbiddenInClause,
)
from ConfigSpace.hyperparameters import (
    CategoricalHyperparameter as Cat,
    Constant,
    OrdinalHyperparameter as Ord,
    UniformFloatHyperparameter as Float,
    UniformIntegerHyperparameter as Int,
)

OUT = Path(__file__).resolve().parent.parent / "core" / "tests" / "fixtures" / "configspace"
VERSION = ConfigSpace.__version__
LEGACY = int(VERSION.split(".")[0]) < 1
SAMPLES = 4


def native(v):
    """Plain Python value of a numpy scalar, so json writes it as ConfigSpace meant it."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, (str, np.str_)):
        return str(v)
    return v


def add_all(cs, hps=(), conditions=(), forbiddens=()):
    if LEGACY:
        cs.add_hyperparameters(list(hps))
        cs.add_conditions(list(conditions))
        cs.add_forbidden_clauses(list(forbiddens))
    else:
        cs.add(list(hps), list(conditions), list(forbiddens))


def names_of(cs):
    return list(cs.get_hyperparameter_names()) if LEGACY else list(cs.keys())


def hp_of(cs, name):
    return cs.get_hyperparameter(name) if LEGACY else cs[name]


def parents_of(cs, name):
    parents = cs.get_parents_of(name) if LEGACY else cs.parents_of[name]
    return [p.name for p in parents]


def values_of(config):
    d = config.get_dictionary() if LEGACY else dict(config)
    return {k: native(v) for k, v in d.items()}


def vector_of(config):
    return [None if math.isnan(x) else float(x) for x in config.get_array()]


def type_name(hp):
    return {
        "UniformFloatHyperparameter": "uniform_float",
        "UniformIntegerHyperparameter": "uniform_int",
        "CategoricalHyperparameter": "categorical",
        "OrdinalHyperparameter": "ordinal",
        "Constant": "constant",
    }[type(hp).__name__]


def json_text(cs):
    if LEGACY:
        from ConfigSpace.read_and_write import json as cs_json

        return cs_json.write(cs)
    from io import StringIO

    buffer = StringIO()
    cs.to_json(buffer, indent=2)
    return buffer.getvalue()


def record(config, cs):
    active = sorted(cs.get_active_hyperparameters(config))
    parents = {n: parents_of(cs, n) for n in names_of(cs)}
    # ConfigSpace evaluates a NEQ condition on an inactive (NaN) parent as true; list such cases.
    active_with_inactive_parent = sorted(
        n for n in active if any(p not in active for p in parents[n])
    )
    return {
        "values": values_of(config),
        "vector": vector_of(config),
        "active": active,
        "active_with_inactive_parent": active_with_inactive_parent,
    }


def write(name, cs, extra_configs=()):
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{name}.json").write_text(json_text(cs) + "\n")
    cs.seed(7)
    default = cs.get_default_configuration()
    configs = [default] + list(cs.sample_configuration(SAMPLES)) + list(extra_configs)
    expected = {
        "configspace_version": VERSION,
        "order": names_of(cs),
        "hyperparameters": {
            n: {
                "type": type_name(hp_of(cs, n)),
                "default": native(hp_of(cs, n).default_value),
                "parents": parents_of(cs, n),
            }
            for n in names_of(cs)
        },
        "default_configuration": values_of(default),
        "configurations": [record(c, cs) for c in configs],
    }
    (OUT / f"{name}.expected.json").write_text(json.dumps(expected, indent=1) + "\n")
    print(f"wrote {name} ({len(names_of(cs))} hyperparameters, {len(configs)} configurations)")


def basic():
    cs = ConfigurationSpace()
    add_all(
        cs,
        [
            Float("lr", 1e-5, 1.0, log=True),
            Float("momentum", 0.0, 1.0, default_value=0.9),
            Float("offset", -3.0, 5.0),
            Int("layers", 1, 4),
            Int("width", 16, 256, log=True),
            Int("history", 1, 10, default_value=4),
            Cat("activation", ["relu", "tanh", "sigmoid", "selu"]),
            Cat("mixed", [1, 2.5, "s"], default_value=2.5),
            Cat("flag", [True, False], weights=[0.3, 0.7]),
            Ord("size", ["small", "medium", "large"], default_value="medium"),
            Ord("degree", [1, 2, 4, 8]),
            Constant("solver", "ipopt"),
            Constant("epochs", 200),
        ],
    )
    write("basic", cs)


def conditional():
    cs = ConfigurationSpace()
    a = Cat("a", ["x", "y", "z"])
    b = Int("b", 1, 10)
    o = Ord("o", ["lo", "mid", "hi"])
    c = Float("c", 0.0, 1.0)
    d = Float("d", 0.0, 1.0)
    g = Float("g", 0.0, 10.0)
    h = Int("h", 1, 100, log=True)
    e = Cat("e", ["p", "q"])
    add_all(
        cs,
        [a, b, o, c, d, g, h, e],
        [
            EqualsCondition(c, a, "x"),
            NotEqualsCondition(d, c, 0.5),
            OrConjunction(LessThanCondition(g, b, 3), InCondition(g, o, ["hi", "mid"])),
            AndConjunction(GreaterThanCondition(h, b, 5), NotEqualsCondition(h, a, "z")),
            InCondition(e, a, ["y", "z"]),
        ],
        [
            ForbiddenAndConjunction(ForbiddenEqualsClause(a, "y"), ForbiddenInClause(b, [1, 2])),
            ForbiddenEqualsClause(e, "q"),
            ForbiddenAndConjunction(ForbiddenEqualsClause(o, "hi"), ForbiddenEqualsClause(e, "p")),
        ],
    )
    # a = y leaves c inactive, but ConfigSpace still treats d (d | c != 0.5) as active.
    quirk = Configuration(
        cs, values={"a": "y", "b": 7, "o": "lo", "d": 0.25, "h": 20, "e": "p"}
    )
    write("conditional", cs, [quirk])


def mlp(history=False):
    cs = ConfigurationSpace()
    layers = Cat("n_hidden_layers", ["1", "2", "3", "4"], default_value="2")
    sizes = [Int(f"hidden_size_{k}", 16, 256, default_value=128) for k in range(1, 5)]
    hps = [
        layers,
        *sizes,
        Cat("nonlintype", ["relu", "tanh", "sigmoid", "selu"]),
        Float("lr", 1e-5, 1.0, default_value=1e-3, log=True),
        Cat("batchnorm", ["false", "true"]),
    ]
    if history:
        hps.append(Int("history", 1, 10, default_value=4))
    conditions = [
        InCondition(sizes[k - 1], layers, [str(j) for j in range(k, 5)]) for k in range(2, 5)
    ]
    return cs, hps, conditions


def autoselect():
    def sub_space(hps, conditions=(), forbiddens=()):
        cs = ConfigurationSpace()
        add_all(cs, hps, conditions, forbiddens)
        return cs

    cs_mlp, hps, conds = mlp()
    nonlin = hps[5]
    batchnorm = hps[7]
    mlp_space = sub_space(
        hps,
        conds,
        [ForbiddenAndConjunction(ForbiddenEqualsClause(nonlin, "selu"), ForbiddenEqualsClause(batchnorm, "true"))],
    )
    _, hps, conds = mlp(history=True)
    armlp_space = sub_space(hps, conds)

    def basis(prefix_hps):
        poly = Cat("poly_basis", ["false", "true"])
        degree = Int("poly_degree", 2, 8, default_value=3)
        trig = Cat("trig_basis", ["false", "true"])
        freq = Int("trig_freq", 1, 8, default_value=1)
        return (
            prefix_hps + [poly, degree, trig, freq],
            [EqualsCondition(degree, poly, "true"), EqualsCondition(freq, trig, "true")],
        )

    hps, conds = basis(
        [Cat("time_mode", ["discrete", "continuous"]), Float("threshold", 1e-5, 10.0, default_value=1e-2, log=True)]
    )
    sindy_space = sub_space(hps, conds)
    method = Cat("method", ["lstsq", "lasso", "stable"])
    alpha = Float("lasso_alpha", 1e-10, 1e2, default_value=1.0, log=True)
    hps, conds = basis([method, alpha])
    koopman_space = sub_space(hps, conds + [EqualsCondition(alpha, method, "lasso")])
    arx_space = sub_space([Int("history", 1, 10, default_value=4)])
    gp_space = sub_space(
        [Int("induce_count", 50, 200, default_value=100), Float("learning_rate", 1e-5, 10.0, default_value=0.1)]
    )

    subs = [
        ("MLP", mlp_space),
        ("ARMLP", armlp_space),
        ("SINDy", sindy_space),
        ("ARX", arx_space),
        ("Koopman", koopman_space),
        ("ApproximateGP", gp_space),
    ]
    cs = ConfigurationSpace()
    model = Cat("model", [name for name, _ in subs])
    add_all(cs, [model])
    for name, sub in subs:
        cs.add_configuration_space(name, sub, parent_hyperparameter={"parent": model, "value": name})
    write("autoselect", cs)


def legacy_autompc():
    _, hps, conds = mlp()
    mlp_space = ConfigurationSpace()
    add_all(mlp_space, hps, conds)
    sindy_space = ConfigurationSpace()
    poly = Cat("poly_basis", ["false", "true"])
    degree = Int("poly_degree", 2, 8, default_value=3)
    add_all(
        sindy_space,
        [Cat("time_mode", ["discrete", "continuous"]), Float("threshold", 1e-5, 10.0, default_value=1e-2, log=True), poly, degree, Constant("iterations", 20)],
        [EqualsCondition(degree, poly, "true")],
    )
    cs = ConfigurationSpace()
    model = Cat("model", ["MLP", "SINDy"])
    add_all(cs, [model, Ord("horizon", [5, 10, 20], default_value=10), Cat("flag", [True, False], default_value=True, weights=[0.3, 0.7])])
    cs.add_configuration_space("MLP", mlp_space, parent_hyperparameter={"parent": model, "value": "MLP"})
    cs.add_configuration_space("SINDy", sindy_space, parent_hyperparameter={"parent": model, "value": "SINDy"})
    cs.add_forbidden_clause(
        ForbiddenAndConjunction(ForbiddenEqualsClause(cs.get_hyperparameter("SINDy:time_mode"), "continuous"), ForbiddenInClause(cs.get_hyperparameter("horizon"), [20]))
    )
    write("legacy_autompc", cs)


if __name__ == "__main__":
    print(f"ConfigSpace {VERSION}", file=sys.stderr)
    if LEGACY:
        legacy_autompc()
    else:
        basic()
        conditional()
        autoselect()
