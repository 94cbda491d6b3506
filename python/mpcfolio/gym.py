"""mpcfolio's robots as Gymnasium environments: every benchmark and variant (MuJoCo robots,
URDF robots on Rapier, the analytic systems), e.g. ``mpcfolio.gym.make("HopperBigThigh")``
or ``gymnasium.make("mpcfolio/HopperBigThigh-v0")`` (registered when mpcfolio is imported
with gymnasium installed).

Observation: the benchmark's full state (its ``state_names``); action: its controls within
their bounds. ``reset(seed=...)`` draws from the data's initial-state distribution (for the
MuJoCo robots, Gym's reset noise); ``options={"task_start": True}`` starts from the task's
fixed initial state instead. The reward is the task's per-step share (the benchmark's own
reward for reward-scored tasks, else −dt or −1 per step outside the goal set), and the
episode is truncated after the task's steps; ``info["score"]`` at its end is the task score
exactly as mpcfolio's tables report it (lower is better). An unstable simulation step
terminates the episode with ``info["unstable"]``.
"""

from __future__ import annotations

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import _mpcfolio

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - exercised only without gymnasium
    raise ImportError("mpcfolio.gym needs gymnasium: pip install gymnasium") from e

NAMESPACE = "mpcfolio"


class MpcfolioEnv(gymnasium.Env):
    """One mpcfolio benchmark as a Gymnasium environment."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        benchmark: Optional[str] = None,
        render_mode: Optional[str] = None,
        _simulation: Optional["_mpcfolio.Simulation"] = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: mpcfolio's environments do not render")
        self._sim = _simulation if _simulation is not None else _mpcfolio.Simulation(benchmark, 0)
        self.benchmark = self._sim.name
        self.state_names: List[str] = self._sim.state_names
        self.control_names: List[str] = self._sim.control_names
        self.dt: float = self._sim.dt
        self.max_steps: int = self._sim.steps
        low, high = zip(*self._sim.control_bounds) if self.control_names else ((), ())
        self.action_space = spaces.Box(
            np.array(low, dtype=np.float64), np.array(high, dtype=np.float64), dtype=np.float64
        )
        n = len(self.state_names)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float64)
        self.metadata = {"render_modes": [], "render_fps": 1.0 / self.dt}
        self._x = np.zeros(n)
        self._states: List[np.ndarray] = []
        self._controls: List[np.ndarray] = []

    def reset(
        self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._sim.seed(int(seed))
        elif not hasattr(self, "_seeded"):
            # Unseeded: a draw from NumPy's generator that Env.reset made.
            self._sim.seed(int(self.np_random.integers(0, 2**63 - 1)))
        self._seeded = True
        if options and options.get("task_start"):
            self._x = self._sim.initial_state()
        else:
            self._x = self._sim.sample_initial_state()
        self._states = [self._x.copy()]
        self._controls = []
        return self._x.copy(), {}

    def step(self, action: Any) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        u = np.clip(
            np.asarray(action, dtype=np.float64).reshape(self.action_space.shape),
            self.action_space.low,
            self.action_space.high,
        )
        x_next, reward, unstable = self._sim.transition(self._x, u)
        self._controls.append(u)
        self._states.append(x_next)
        self._x = x_next
        info: Dict[str, Any] = {}
        terminated = unstable is not None or not np.all(np.isfinite(x_next))
        if terminated:
            info["unstable"] = unstable or "non-finite state"
        truncated = len(self._controls) >= self.max_steps and not terminated
        if truncated:
            score = self._sim.score(np.array(self._states), np.array(self._controls))
            info["score"] = score
        return x_next.copy(), reward, terminated, truncated, info

    def task_score(self) -> Optional[float]:
        """The task score of the episode so far (None if the task cannot score it)."""
        if not self._controls:
            return None
        return self._sim.score(np.array(self._states), np.array(self._controls))


def from_urdf(
    path: str,
    controls: Sequence[str],
    dt: float = 0.05,
    substeps: int = 10,
    control_bounds: Optional[Tuple[float, float]] = None,
    ground: Optional[float] = None,
    floating_base: Optional[float] = None,
) -> MpcfolioEnv:
    """An environment of a user's URDF robot on Rapier, as ``mpcfolio data generate --urdf``
    builds it: torques (forces for prismatic joints) on the `controls` joints, bounded by
    `control_bounds` or each joint's effort limit; a ground plane at `ground`; a free root
    link starting at height `floating_base`. Its task holds the URDF pose."""
    sim = _mpcfolio.Simulation.from_urdf(
        os.fspath(path), list(controls), dt, substeps, control_bounds, ground, floating_base
    )
    return MpcfolioEnv(_simulation=sim)


class MpcfolioVecEnv(gymnasium.vector.VectorEnv):
    """n environments of one benchmark, stepped together in Rust threads (one per core), with
    their episodes kept in Rust: a step is one call.

    Episodes reset in the same step they end (``autoreset_mode`` SAME_STEP): the observation
    returned is the new episode's first, and ``infos["final_obs"]`` (with ``"_final_obs"``
    marking which) holds the last one of the episode that ended, ``infos["score"]`` its task
    score. Actions are clipped to the bounds, as the single environment does."""

    def __init__(self, benchmark: str, n: int, threads: Optional[int] = None) -> None:
        self._vec = _mpcfolio.VecSimulation(benchmark, n, threads)
        single = MpcfolioEnv(benchmark)
        self.benchmark = benchmark
        self.num_envs = n
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.observation_space = gymnasium.vector.utils.batch_space(single.observation_space, n)
        self.action_space = gymnasium.vector.utils.batch_space(single.action_space, n)
        self.max_steps = single.max_steps
        self.metadata = {
            "render_modes": [],
            "autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP,
        }

    def reset(
        self, *, seed: Optional[Any] = None, options: Optional[Dict[str, Any]] = None
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        seeds = None
        if seed is not None:
            if isinstance(seed, (list, tuple)):
                seeds = [int(s) for s in seed]
            else:
                seeds = [int(seed) + i for i in range(self.num_envs)]
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seeds is None and not getattr(self, "_seeded", False):
            # Unseeded: draws from NumPy's generator, as the single environment does.
            seeds = [int(s) for s in self.np_random.integers(0, 2**63 - 1, size=self.num_envs)]
        self._seeded = True
        task_start = bool(options and options.get("task_start"))
        return self._vec.reset(seeds, task_start), {}

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        actions = np.asarray(actions, dtype=np.float64).reshape(self.action_space.shape)
        obs, rewards, terminated, truncated, final, scores = self._vec.step_episodes(actions)
        done = terminated | truncated
        infos: Dict[str, Any] = {}
        if done.any():
            infos = {"final_obs": final, "_final_obs": done, "score": scores, "_score": truncated}
        return obs, rewards, terminated, truncated, infos


def make_vec(name: str, n: int, threads: Optional[int] = None) -> MpcfolioVecEnv:
    """n environments of benchmark `name`, stepped together in Rust threads."""
    return MpcfolioVecEnv(name, n, threads)


def names(builtin_only: bool = False) -> List[str]:
    """Every benchmark an environment can be made for (the built-in ones alone, without
    loading plugin libraries, with `builtin_only`)."""
    return [name for name, _ in _mpcfolio.benchmarks(builtin_only)]


def make(name: str, **kwargs: Any) -> MpcfolioEnv:
    """The environment of benchmark `name` (without Gymnasium's wrappers: use
    ``gymnasium.make("mpcfolio/NAME-v0")`` for those)."""
    return MpcfolioEnv(name, **kwargs)


def env_id(name: str) -> str:
    return f"{NAMESPACE}/{name}-v0"


def register_all(builtin_only: bool = False) -> None:
    """Registers ``mpcfolio/NAME-v0`` for every benchmark (idempotent); at import the built-in
    ones, and the plugins' after ``mpcfolio.load_plugins``."""
    for name in names(builtin_only):
        eid = env_id(name)
        if eid in gymnasium.registry:
            continue
        gymnasium.register(
            id=eid,
            entry_point="mpcfolio.gym:MpcfolioEnv",
            kwargs={"benchmark": name},
            max_episode_steps=None,
        )
