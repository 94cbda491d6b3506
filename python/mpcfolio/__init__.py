"""mpcfolio from Python: automatically tuned data-driven model predictive control.

The package is thin over mpcfolio's Rust core (the extension ``mpcfolio._mpcfolio``), and its
nouns are the command line's:

* data: :class:`Dataset`, :func:`generate`
* models: :func:`tune_model` (a :class:`TuningRun`), :class:`Model`, :func:`model_score`
* controllers: :class:`Controller`, :func:`tune_control`
* ask/tell Bayesian optimisation: :class:`Optimizer`
* plugins: :func:`load_plugins`, :func:`plugins`
* the robots as Gymnasium environments: :mod:`mpcfolio.gym`

Arrays are NumPy float64. Errors are :class:`Error` (with :class:`DataError`,
:class:`SpaceError` and :class:`PluginError`), carrying the command line's message. Long calls
release the GIL; Ctrl-C interrupts a tuning run, which stays resumable (``resume=True``).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _mpcfolio
from ._mpcfolio import DataError, Error, PluginError, SpaceError

__version__: str = _mpcfolio.__version__

__all__ = [
    "Controller",
    "DataError",
    "Dataset",
    "Error",
    "Model",
    "Optimizer",
    "PluginError",
    "SpaceError",
    "TuningRun",
    "ControlRun",
    "generate",
    "load_plugins",
    "model_score",
    "model_space",
    "plugins",
    "tune_control",
    "tune_model",
]

# Worker processes of a tuning run are this interpreter running `python -m mpcfolio worker`.
_mpcfolio.set_self_command([sys.executable, "-m", "mpcfolio"])

PathLike = Union[str, "os.PathLike[str]"]


def _f64(array: Any, ndim: int, what: str) -> np.ndarray:
    """A C-contiguous float64 view of `array` (a copy only when its layout or type differ)."""
    out = np.ascontiguousarray(array, dtype=np.float64)
    if out.ndim != ndim:
        raise DataError(f"{what}: {out.ndim}-d array, expected {ndim}-d")
    return out


class Dataset:
    """Trajectories of one system: states (rows × n), controls (rows × m), and `offsets`, where
    trajectory i is rows ``offsets[i]:offsets[i+1]``. ``controls[t]`` is applied at
    ``states[t]``; a trajectory's last control row is unused.

    >>> ds = Dataset(states, controls, [0, 200, 400], state_names=["x", "v"],
    ...              control_names=["u"], dt=0.05)
    """

    __slots__ = ("_inner",)

    def __init__(
        self,
        states: Any,
        controls: Any,
        offsets: Sequence[int],
        state_names: Sequence[str],
        control_names: Sequence[str],
        dt: float,
        provenance: Optional[Dict[str, Any]] = None,
    ) -> None:
        states = _f64(states, 2, "states")
        controls = _f64(controls, 2, "controls")
        offsets = np.ascontiguousarray(offsets, dtype=np.int64)
        self._inner = _mpcfolio.Dataset(
            states, controls, offsets, list(state_names), list(control_names), float(dt),
            provenance,
        )

    @classmethod
    def _wrap(cls, inner: "_mpcfolio.Dataset") -> "Dataset":
        ds = cls.__new__(cls)
        ds._inner = inner
        return ds

    @classmethod
    def load(cls, path: PathLike) -> "Dataset":
        """Reads an mpcfolio ``.npz`` dataset (as ``mpcfolio data generate`` writes)."""
        return cls._wrap(_mpcfolio.Dataset.load(os.fspath(path)))

    def save(self, path: PathLike) -> None:
        """Writes the dataset as an mpcfolio ``.npz``, atomically."""
        self._inner.save(os.fspath(path))

    @property
    def states(self) -> np.ndarray:
        """Every trajectory's states, stacked (rows × n)."""
        return self._inner.states

    @property
    def controls(self) -> np.ndarray:
        """Every trajectory's controls, stacked (rows × m)."""
        return self._inner.controls

    @property
    def offsets(self) -> np.ndarray:
        """Where each trajectory begins in the stacked rows, and the row count last."""
        return self._inner.offsets

    @property
    def state_names(self) -> List[str]:
        return self._inner.state_names

    @property
    def control_names(self) -> List[str]:
        return self._inner.control_names

    @property
    def dt(self) -> float:
        return self._inner.dt

    @property
    def provenance(self) -> Dict[str, Any]:
        """Where the data came from (benchmark, variant, generator, seed, ...)."""
        return self._inner.provenance

    def content_hash(self) -> str:
        """SHA-256 of names, dt and values (not the provenance): what runs record."""
        return self._inner.content_hash()

    def total_steps(self) -> int:
        return self._inner.total_steps()

    def __len__(self) -> int:
        return len(self._inner)

    def trajectories(self) -> List[Tuple[np.ndarray, np.ndarray]]:
        """Each trajectory as ``(states, controls)``."""
        return self._inner.trajectories()

    def subset(self, indices: Iterable[int]) -> "Dataset":
        """The trajectories at `indices` (repeats allowed)."""
        return Dataset._wrap(self._inner.subset([int(i) for i in indices]))

    def split(
        self, validation: float = 0.15, test: float = 0.15, seed: int = 0
    ) -> Tuple["Dataset", "Dataset", "Dataset"]:
        """The paper's split by trajectory into (train, validation, test), seeded."""
        train, val, test_ = self._inner.split(validation, test, seed)
        return Dataset._wrap(train), Dataset._wrap(val), Dataset._wrap(test_)

    def __repr__(self) -> str:
        return repr(self._inner)


def generate(
    benchmark: str,
    trajs: int = 100,
    steps: int = 200,
    seed: int = 100,
    input: str = "uniform",
    on_unstable: str = "fail",
) -> Dataset:
    """Generates a dataset as ``mpcfolio data generate`` does: `trajs` trajectories of `steps`
    steps from the benchmark's data distribution, with `input` (uniform, prbs, random-walk,
    multisine) controls. The same arguments give the same data as the CLI."""
    return Dataset._wrap(_mpcfolio.generate(benchmark, trajs, steps, seed, input, on_unstable))


Model = _mpcfolio.Model


def model_score(
    data: Dataset,
    config: Dict[str, Any],
    folds: int = 3,
    holdout: Optional[float] = None,
    horizon: int = 1,
    seed: int = 0,
) -> Dict[str, Any]:
    """Fits and scores one configuration (``{"model": "ARX", "ARX:history": 4}``, unset
    hyperparameters at their defaults) by k-fold CV or a holdout, as ``mpcfolio model score``:
    ``{"config", "score", "fold_scores", "wall_s"}``."""
    return _mpcfolio.model_score(data, config, folds, holdout, horizon, seed)


def model_space(models: Union[str, Sequence[str]] = "auto", configspace: bool = False) -> str:
    """The configuration space ``tune model`` searches over these classes, as JSON text
    (ours, or ConfigSpace's with ``configspace=True``)."""
    names = [models] if isinstance(models, str) else list(models)
    return _mpcfolio.model_space(names, configspace)


def plugins() -> List[Dict[str, Any]]:
    """The registered plugins, the rows of ``mpcfolio plugins list``: kind, name, version,
    space_size, source."""
    return _mpcfolio.plugins()


def load_plugins(path: PathLike) -> None:
    """Loads plugin libraries from a directory (or one file), as ``--plugins``. Plugins load
    once per process: call it before anything that uses a plugin. Their benchmarks become
    Gymnasium environments too."""
    _mpcfolio.load_plugins(os.fspath(path))
    if "mpcfolio.gym" in sys.modules:
        sys.modules["mpcfolio.gym"].register_all()


def _read_jsonl(path: Path) -> List[Dict[str, Any]]:
    if not path.exists():
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def _flatten_trial(trial: Dict[str, Any]) -> Dict[str, Any]:
    """A trial record with its configuration's entries as columns, for a DataFrame."""
    row = {k: v for k, v in trial.items() if k != "config"}
    for k, v in (trial.get("config") or {}).items():
        row[k] = v
    return row


class TuningRun:
    """A ``tune model`` run directory: its trials, incumbent and fitted model."""

    def __init__(self, path: PathLike) -> None:
        self.path = Path(path)
        if not (self.path / "run.json").exists():
            raise DataError(f"{self.path}: not a tuning run (no run.json)")

    @property
    def trials(self) -> List[Dict[str, Any]]:
        """One dict per finished trial (id, status, score, wall_s, class, and each
        hyperparameter as its own key), so ``pandas.DataFrame(run.trials)`` works."""
        return [_flatten_trial(t) for t in _read_jsonl(self.path / "trials.jsonl")]

    @property
    def incumbent(self) -> Dict[str, Any]:
        """The best configuration and its score: ``{"config": {...}, "score": ...}``."""
        with open(self.path / "incumbent.json") as f:
            return json.load(f)

    @property
    def model(self) -> "_mpcfolio.Model":
        """The incumbent refitted on all the data."""
        return Model.load(os.fspath(self.path))

    def __repr__(self) -> str:
        return f"TuningRun({str(self.path)!r}, {len(self.trials)} trials)"


class ControlRun(TuningRun):
    """A ``tune control`` run directory: trials, incumbent and the tuned controller."""

    @property
    def controller(self) -> "Controller":
        return Controller.from_run(self.path)


def _in_notebook() -> bool:
    try:
        from IPython import get_ipython  # type: ignore

        shell = get_ipython()
    except ImportError:
        return False
    return shell is not None and type(shell).__name__ == "ZMQInteractiveShell"


class _TrialProgress:
    """A progress bar fed from the run directory's trials.jsonl while a run works (the CLI
    draws its own on a terminal; this one is for notebooks, through tqdm when installed)."""

    def __init__(self, trials: Path, total: int, label: str) -> None:
        import threading

        self._trials, self._total, self._label = trials, total, label
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def _count(self) -> int:
        try:
            with open(self._trials, "rb") as f:
                return sum(1 for line in f if line.strip())
        except OSError:
            return 0

    def _poll(self) -> None:
        try:
            from tqdm.auto import tqdm  # type: ignore
        except ImportError:
            tqdm = None
        bar = tqdm(total=self._total, desc=self._label) if tqdm else None
        shown = -1
        while True:
            stopped = self._stop.wait(0.5)
            done = self._count()
            if done != shown:
                if bar is not None:
                    bar.update(done - max(shown, 0))
                else:
                    print(f"\r{self._label}: {done}/{self._total} trials", end="", flush=True)
                shown = done
            if stopped:
                break
        if bar is not None:
            bar.close()
        else:
            print()

    def __enter__(self) -> "_TrialProgress":
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()


def _progress(show: Optional[bool], out: Path, total: int, label: str) -> Any:
    """The notebook's progress bar, or nothing (a terminal has the CLI's own)."""
    import contextlib

    if show is None:
        show = _in_notebook()
    return _TrialProgress(out / "trials.jsonl", total, label) if show else contextlib.nullcontext()


def _data_file(data: Union[Dataset, PathLike], out: Path) -> str:
    if isinstance(data, Dataset):
        path = out / "data.npz"
        data.save(path)
        return os.fspath(path)
    return os.fspath(data)


def _out_dir(out: Optional[PathLike], prefix: str) -> Path:
    if out is None:
        return Path(tempfile.mkdtemp(prefix=prefix))
    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    return path


def _names(value: Union[str, Sequence[str]]) -> str:
    return value if isinstance(value, str) else ",".join(value)


def tune_model(
    data: Union[Dataset, PathLike],
    iters: int = 100,
    models: Union[str, Sequence[str]] = "auto",
    portfolio: str = "default",
    portfolio_size: int = 10,
    folds: int = 3,
    holdout: Optional[float] = None,
    horizon: int = 1,
    jobs: int = 2,
    timeout: float = 600.0,
    seed: int = 0,
    out: Optional[PathLike] = None,
    resume: bool = False,
    executor: str = "local",
    progress: Optional[bool] = None,
) -> TuningRun:
    """Tunes the model class and its hyperparameters by Bayesian optimisation warm-started
    from a portfolio, as ``mpcfolio tune model``, and refits the incumbent.

    `data` is a :class:`Dataset` or an ``.npz`` path; `models` ``"auto"``, ``"all"`` or class
    names; `portfolio` ``"default"``, ``"none"`` or a portfolio file. Trials run in `jobs`
    worker processes, each limited to `timeout` seconds. `out` is the run directory (a new
    temporary one when None); with ``resume=True`` an interrupted run there continues.
    A progress bar shows on a terminal (the command line's) and in a notebook (tqdm's when
    installed; `progress` forces it on or off)."""
    out_dir = _out_dir(out, "mpcfolio-tune-")
    args = [
        "tune", "model", "--data", _data_file(data, out_dir), "--iters", str(iters),
        "--models", _names(models), "--portfolio", portfolio,
        "--portfolio-size", str(portfolio_size), "--horizon", str(horizon),
        "--jobs", str(jobs), "--timeout", str(timeout), "--seed", str(seed),
        "--executor", executor, "--out", os.fspath(out_dir),
    ]
    args += ["--holdout", str(holdout)] if holdout is not None else ["--folds", str(folds)]
    if resume:
        args.append("--resume")
    with _progress(progress, out_dir, iters, "tune model"):
        _mpcfolio.run(args)
    return TuningRun(out_dir)


def tune_control(
    benchmark: str,
    data: Union[Dataset, PathLike],
    iters: int = 100,
    models: Union[str, Sequence[str]] = "auto",
    optimizers: Union[str, Sequence[str]] = "auto",
    surrogate_iters: int = 20,
    warm_start: Union[str, PathLike, None] = None,
    bootstraps: Optional[int] = None,
    surrogate_quantile: Optional[float] = None,
    jobs: int = 2,
    timeout: float = 600.0,
    seed: int = 0,
    out: Optional[PathLike] = None,
    resume: bool = False,
    extra_args: Sequence[str] = (),
    progress: Optional[bool] = None,
) -> ControlRun:
    """Tunes model, cost and optimizer together on `benchmark`, scoring each controller in
    closed loop, as ``mpcfolio tune control``. `warm_start` is ``"default"`` (the shipped
    control portfolio, the command's default when None), ``"none"`` (the reference's
    protocol) or a file. `bootstraps` (extra bootstrap surrogates) and `surrogate_quantile`
    (a trial's score over its surrogates) default to the command's (2 and 0.75); 0 and 0.5
    are the reference's single surrogate and median. `extra_args` passes further flags of
    that command through (e.g. ``["--mode", "two-stage"]``)."""
    out_dir = _out_dir(out, "mpcfolio-control-")
    args = [
        "tune", "control", "--benchmark", benchmark, "--data", _data_file(data, out_dir),
        "--iters", str(iters), "--models", _names(models), "--optimizers", _names(optimizers),
        "--surrogate-iters", str(surrogate_iters), "--jobs", str(jobs),
        "--timeout", str(timeout), "--seed", str(seed), "--out", os.fspath(out_dir),
    ]
    if warm_start is not None:
        args += ["--warm-start", os.fspath(warm_start)]
    if bootstraps is not None:
        args += ["--bootstraps", str(bootstraps)]
    if surrogate_quantile is not None:
        args += ["--surrogate-quantile", repr(float(surrogate_quantile))]
    if resume:
        args.append("--resume")
    args += list(extra_args)
    with _progress(progress, out_dir, iters, "tune control"):
        _mpcfolio.run(args)
    return ControlRun(out_dir)


class Controller:
    """An MPC controller: a model, a cost and an optimizer (a controller file)."""

    __slots__ = ("_inner",)

    def __init__(self, inner: "_mpcfolio.Controller") -> None:
        self._inner = inner

    @classmethod
    def from_file(
        cls, path: PathLike, model: Optional[PathLike] = None, benchmark: Optional[str] = None
    ) -> "Controller":
        """A controller file (e.g. examples/controllers/cartpole-paper-ilqr.json); `model`
        replaces its model (a tuning run or model.json), `benchmark` its benchmark."""
        model_path = None if model is None else os.fspath(model)
        return cls(_mpcfolio.Controller.from_file(os.fspath(path), model_path, benchmark))

    @classmethod
    def from_run(cls, path: PathLike) -> "Controller":
        """The tuned controller of a ``tune control`` run directory."""
        return cls.from_file(path)

    @property
    def benchmark(self) -> str:
        return self._inner.benchmark

    @property
    def optimizer(self) -> str:
        return self._inner.optimizer

    def reset(self) -> None:
        """Starts a new episode (forgets the history and the optimizer's warm start)."""
        self._inner.reset()

    def step(self, obs: Any) -> np.ndarray:
        """The control for observation `obs`, the episode so far being the earlier calls."""
        return self._inner.step(_f64(obs, 1, "obs"))

    def evaluate(
        self, benchmark: Optional[str] = None, episodes: int = 1, seed: int = 0
    ) -> Tuple[float, Dict[str, Any]]:
        """Closed loop on the true dynamics, as ``mpcfolio control eval``: the mean score over
        `episodes` (the first from the task's start, the others from seeded draws) and the
        first episode's trajectory (states, controls, names, termination)."""
        inner = self._inner
        if benchmark is not None and benchmark != inner.benchmark:
            raise Error(
                f"benchmark: {benchmark}: load the controller with "
                f"Controller.from_file(path, benchmark={benchmark!r}) to run it there"
            )
        results = inner.evaluate(episodes, seed)
        scores = [score for score, _ in results]
        return float(np.mean(scores)), results[0][1]

    def __repr__(self) -> str:
        return f"Controller({self.optimizer} on {self.benchmark})"


class Optimizer:
    """Ask/tell Bayesian optimisation (mpcfolio's SMAC-style BO) over a configuration space.

    `space` is our space JSON, ConfigSpace's JSON text, or a ``ConfigSpace.ConfigurationSpace``;
    `init` ``"sobol"`` (SMAC's initial design), ``"random"``, ``"default"``, a list of
    configuration dicts (a portfolio: evaluated first, in order) or a portfolio file.
    Configurations are plain dicts, which ``ConfigSpace.Configuration(space, values=...)``
    accepts.
    """

    def __init__(
        self,
        space: Any,
        seed: int = 0,
        init: Union[str, Sequence[Dict[str, Any]], None] = "sobol",
        n_init: Optional[int] = None,
        budget: int = 100,
    ) -> None:
        self._configspace = None
        if type(space).__name__ == "ConfigurationSpace":
            self._configspace = space
            text = _configspace_json(space)
        elif isinstance(space, (dict, list)):
            text = json.dumps(space)
        else:
            text = os.fspath(space) if isinstance(space, os.PathLike) else str(space)
            if not text.lstrip().startswith("{"):
                text = Path(text).read_text()
        if isinstance(init, os.PathLike):
            init = os.fspath(init)
        if init is not None and not isinstance(init, str):
            init = [dict(c) for c in init]
        self._inner = _mpcfolio.Optimizer(text, seed, init, n_init, budget)

    def ask(self, n: int = 1) -> List[Dict[str, Any]]:
        """`n` new trials, each ``{"id", "config", "origin"}``; fewer once the space is
        exhausted."""
        return self._inner.ask(n)

    def tell(self, id: int, cost: Optional[float], status: str = "success") -> None:
        """Reports trial `id`'s cost; status ``success``, ``crashed``, ``timeout`` or
        ``invalid`` (a failed trial may pass ``cost=None``)."""
        self._inner.tell(id, cost, status)

    def tell_known(
        self, config: Dict[str, Any], cost: Optional[float], status: str = "success"
    ) -> int:
        """Reports a configuration evaluated elsewhere; returns its trial id."""
        return self._inner.tell_known(dict(config), cost, status)

    @property
    def trials(self) -> List[Dict[str, Any]]:
        return self._inner.trials

    @property
    def incumbent(self) -> Optional[Dict[str, Any]]:
        return self._inner.incumbent

    def configspace(self) -> Any:
        """The space as a ``ConfigSpace.ConfigurationSpace`` (the one given, else rebuilt from
        its JSON)."""
        if self._configspace is not None:
            return self._configspace
        import ConfigSpace

        text = self._inner.space_configspace_json()
        if hasattr(ConfigSpace.ConfigurationSpace, "from_serialized_dict"):
            return ConfigSpace.ConfigurationSpace.from_serialized_dict(json.loads(text))
        from ConfigSpace.read_and_write import json as cs_json

        return cs_json.read(text)


def _configspace_json(space: Any) -> str:
    """ConfigSpace's own JSON of a ConfigurationSpace (1.x ``to_serialized_dict``, else the
    0.x ``read_and_write.json`` writer)."""
    if hasattr(space, "to_serialized_dict"):
        return json.dumps(space.to_serialized_dict())
    from ConfigSpace.read_and_write import json as cs_json

    return cs_json.write(space)


def _register_gym() -> None:
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return
    from . import gym as _gym

    _gym.register_all(builtin_only=True)


# Not for `python -m mpcfolio` (a worker or the CLI, which make no environments): while -m
# imports the package, sys.argv[0] is "-m".
if sys.argv[:1] != ["-m"]:
    _register_gym()
