"""The Python package against independent computations: NumPy reading our files, the
`mpcfolio` binary, finite differences, ConfigSpace and Gymnasium's own environment checker."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mpcfolio

ROOT = Path(__file__).resolve().parents[2]
BIN = os.environ.get("MPCFOLIO_BIN", str(ROOT / "target" / "release" / "mpcfolio"))
needs_bin = pytest.mark.skipif(not Path(BIN).exists(), reason="the mpcfolio binary is not built")


def cli(*args, cwd=None):
    out = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True, cwd=cwd)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.fixture(scope="module")
def cartpole():
    return mpcfolio.generate("cartpole-swingup", trajs=12, steps=60, seed=3)


# ---- data -----------------------------------------------------------------------------------


def test_dataset_round_trip_is_what_numpy_reads(tmp_path):
    rng = np.random.default_rng(0)
    states = rng.normal(size=(30, 2))
    controls = rng.normal(size=(30, 1))
    ds = mpcfolio.Dataset(states, controls, [0, 10, 30], ["x", "v"], ["u"], 0.1)
    assert len(ds) == 2 and ds.total_steps() == 30
    path = tmp_path / "d.npz"
    ds.save(path)
    with np.load(path) as f:
        np.testing.assert_array_equal(f["states"], states)
        np.testing.assert_array_equal(f["controls"], controls)
        np.testing.assert_array_equal(f["offsets"], [0, 10, 30])
        meta = json.loads(str(f["meta"]))
    assert meta["state_names"] == ["x", "v"] and meta["dt"] == 0.1
    back = mpcfolio.Dataset.load(path)
    np.testing.assert_array_equal(back.states, states)
    assert back.content_hash() == ds.content_hash()
    (xs, us), (xs2, _) = back.trajectories()
    np.testing.assert_array_equal(xs, states[:10])
    np.testing.assert_array_equal(xs2, states[10:])
    np.testing.assert_array_equal(us, controls[:10])


def test_dataset_accepts_other_layouts_and_dtypes():
    states = np.asfortranarray(np.arange(20, dtype=np.float32).reshape(10, 2))
    ds = mpcfolio.Dataset(states, np.zeros((10, 1), dtype=int), [0, 5, 10], ["a", "b"], ["u"], 1)
    np.testing.assert_array_equal(ds.states, states.astype(np.float64))


def test_bad_data_raises_data_error_naming_the_field():
    with pytest.raises(mpcfolio.DataError, match="offsets"):
        mpcfolio.Dataset(np.zeros((4, 1)), np.zeros((4, 1)), [0, 5], ["x"], ["u"], 0.1)
    with pytest.raises(mpcfolio.DataError, match="states"):
        mpcfolio.Dataset(np.zeros((4, 2)), np.zeros((4, 1)), [0, 4], ["x"], ["u"], 0.1)
    with pytest.raises(mpcfolio.Error):
        mpcfolio.Dataset(np.full((4, 1), np.nan), np.zeros((4, 1)), [0, 4], ["x"], ["u"], 0.1)
    assert issubclass(mpcfolio.DataError, mpcfolio.Error)


def test_unknown_benchmark_is_a_plugin_error():
    with pytest.raises(mpcfolio.PluginError, match="no-such-robot"):
        mpcfolio.generate("no-such-robot")


@needs_bin
def test_generate_equals_the_command_line(tmp_path, cartpole):
    cli("data", "generate", "--benchmark", "cartpole-swingup", "--trajs", 12, "--steps", 60,
        "--seed", 3, "-o", tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz") as f:
        np.testing.assert_array_equal(f["states"], cartpole.states)
        np.testing.assert_array_equal(f["controls"], cartpole.controls)
        np.testing.assert_array_equal(f["offsets"], cartpole.offsets)
    assert cartpole.provenance["benchmark"] == "cartpole-swingup"


def test_split_is_a_seeded_partition_by_trajectory(cartpole):
    ds = mpcfolio.generate("double-integrator", trajs=20, steps=10, seed=1)
    train, val, test = ds.split(0.15, 0.15, seed=4)
    assert (len(train), len(val), len(test)) == (14, 3, 3)
    rows = lambda d: {tuple(t[0][0]) for t in d.trajectories()}  # noqa: E731
    assert not (rows(train) & rows(val)) and not (rows(train) & rows(test))
    assert len(rows(train) | rows(val) | rows(test)) == 20
    again = ds.split(0.15, 0.15, seed=4)[2]
    np.testing.assert_array_equal(again.states, test.states)


# ---- models ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arx_run(tmp_path_factory, cartpole):
    out = tmp_path_factory.mktemp("arx")
    return mpcfolio.tune_model(cartpole, iters=4, models=["ARX"], portfolio="none", jobs=1,
                               timeout=60, seed=0, out=out / "run")


def test_tune_model_records_its_trials(arx_run):
    trials = arx_run.trials
    assert len(trials) == 4
    scores = [t["score"] for t in trials if t["status"] == "success"]
    assert arx_run.incumbent["score"] == pytest.approx(min(scores))
    pd = pytest.importorskip("pandas")
    frame = pd.DataFrame(trials)
    assert {"id", "score", "status", "ARX:history"} <= set(frame.columns)


def test_model_predict_gives_the_score_numpy_computes(arx_run, cartpole):
    model = arx_run.model
    assert model.class_name == "ARX" and model.state_names == cartpole.state_names
    squared, count = 0.0, 0
    for states, controls in cartpole.trajectories():
        z = model.model_states(states, controls)
        assert z.shape == (len(states), model.state_dim)
        history = model.config.get("history", 1)
        start = history - 1
        predicted = model.predict(z[start:-1], controls[start:-1])
        error = predicted[:, : len(cartpole.state_names)] - states[start + 1:]
        squared += float((error ** 2).sum())
        count += len(error)
    numpy_rmse = np.sqrt(squared / count)
    assert model.score(cartpole, horizon=1)["rmse"] == pytest.approx(numpy_rmse, rel=1e-9)


def test_model_jacobians_match_finite_differences(arx_run, cartpole):
    model = arx_run.model
    states, controls = cartpole.trajectories()[0]
    z = model.model_states(states, controls)[8]
    u = controls[8]
    nxt, a, b = model.jacobians(z, u)
    np.testing.assert_allclose(nxt, model.predict(z[None], u[None])[0], rtol=1e-12)
    h = 1e-6
    for j in range(len(z)):
        dz = np.zeros_like(z)
        dz[j] = h
        fd = (model.predict((z + dz)[None], u[None]) - model.predict((z - dz)[None], u[None]))
        np.testing.assert_allclose(a[:, j], fd[0] / (2 * h), rtol=1e-5, atol=1e-6)
    du = np.array([h])
    fd = model.predict(z[None], (u + du)[None]) - model.predict(z[None], (u - du)[None])
    np.testing.assert_allclose(b[:, 0], fd[0] / (2 * h), rtol=1e-5, atol=1e-6)


def test_model_predict_writes_into_out(arx_run, cartpole):
    model = arx_run.model
    states, controls = cartpole.trajectories()[0]
    z = model.model_states(states, controls)
    fresh = model.predict(z, controls)
    buf = np.full_like(fresh, np.nan)
    assert model.predict(z, controls, out=buf) is buf
    np.testing.assert_array_equal(buf, fresh)
    with pytest.raises(mpcfolio.DataError, match="out: shape"):
        model.predict(z, controls, out=np.zeros((1, model.state_dim)))


def test_model_predict_refuses_non_finite_inputs_unless_told(arx_run):
    model = arx_run.model
    rng = np.random.default_rng(3)
    # Long enough for the vectorised check's lanes and its remainder (1,000 × d is no
    # multiple of 16 for every d).
    z = rng.normal(size=(1000, model.state_dim))
    u = rng.normal(size=(1000, 1))
    for bad in (np.nan, np.inf, -np.inf):
        for where in ((0, 0), (999, model.state_dim - 1), (517, 3)):
            zz = z.copy()
            zz[where] = bad
            with pytest.raises(mpcfolio.DataError, match="states"):
                model.predict(zz, u)
            out = model.predict(zz, u, check_finite=False)  # no check: the model's answer
            assert out.shape == (1000, model.state_dim)
        uu = u.copy()
        uu[999, 0] = bad
        with pytest.raises(mpcfolio.DataError, match="controls"):
            model.predict(z, uu)
    np.testing.assert_array_equal(model.predict(z, u, check_finite=False), model.predict(z, u))


def test_model_predict_refuses_a_wrong_shape(arx_run):
    model = arx_run.model
    with pytest.raises(mpcfolio.DataError, match=r"expected \(rows, \d+\) \(this ARX model's state"):
        model.predict(np.zeros((2, model.state_dim + 1)), np.zeros((2, 1)))


@needs_bin
def test_model_score_equals_the_command_line(tmp_path, cartpole):
    config = {"model": "SINDy", "SINDy:poly_basis": "true"}
    ours = mpcfolio.model_score(cartpole, config, folds=3, seed=1)
    cartpole.save(tmp_path / "c.npz")
    theirs = json.loads(cli("model", "score", "--data", tmp_path / "c.npz", "--config",
                            json.dumps(config), "--folds", 3, "--seed", 1, "--json"))
    assert ours["score"] == theirs["score"]
    assert ours["fold_scores"] == theirs["fold_scores"]


def test_bad_configuration_is_a_space_error(cartpole):
    with pytest.raises(mpcfolio.SpaceError):
        mpcfolio.model_score(cartpole, {"model": "ARX", "ARX:history": "many"})


def test_progress_counts_the_trials_as_they_land(tmp_path, cartpole, capsys):
    mpcfolio.tune_model(cartpole, iters=3, models="ARX", portfolio="none", jobs=1,
                        out=tmp_path / "run", progress=True)
    shown = capsys.readouterr()
    assert "3/3 trials" in shown.out or "3/3" in shown.err


def test_tune_model_resumes(tmp_path, cartpole):
    out = tmp_path / "run"
    mpcfolio.tune_model(cartpole, iters=2, models="ARX", portfolio="none", jobs=1, out=out)
    run = mpcfolio.tune_model(cartpole, iters=4, models="ARX", portfolio="none", jobs=1,
                              out=out, resume=True)
    ids = [t["id"] for t in run.trials]
    assert ids == sorted(set(ids)) and len(ids) == 4


def test_ctrl_c_interrupts_a_tuning_run_which_resumes(tmp_path):
    import signal
    import time

    out = tmp_path / "run"
    script = (
        "import sys, mpcfolio\n"
        "data = mpcfolio.generate('cartpole-swingup', trajs=30, steps=100, seed=1)\n"
        "mpcfolio.tune_model(data, iters=40, models=['MLP'], portfolio='none', jobs=1,\n"
        "                    out=sys.argv[1])\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script, str(out)], stderr=subprocess.PIPE,
                            text=True)
    trials = out / "trials.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and not (trials.exists() and trials.read_text().strip()):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and err.count("KeyboardInterrupt") == 1, err
    done = len(mpcfolio.TuningRun(out).trials)
    assert 1 <= done < 40
    data = mpcfolio.generate("cartpole-swingup", trajs=30, steps=100, seed=1)
    run = mpcfolio.tune_model(data, iters=done + 1, models=["MLP"], portfolio="none", jobs=1,
                              out=out, resume=True)
    ids = [t["id"] for t in run.trials]
    assert ids == list(range(done + 1))


# ---- ask/tell -------------------------------------------------------------------------------


def test_optimizer_round_trips_configspace_and_minimises():
    CS = pytest.importorskip("ConfigSpace")
    cs = CS.ConfigurationSpace(seed=0)
    cs.add([CS.Float("x", (-5.0, 5.0)), CS.Integer("k", (1, 8)),
            CS.Categorical("kind", ["a", "b"])])
    opt = mpcfolio.Optimizer(cs, seed=3, budget=40)

    def cost(c):
        return (c["x"] - 1.3) ** 2 + (c["k"] - 3) ** 2 + (0 if c["kind"] == "b" else 2)

    first_best = None
    for i in range(40):
        (trial,) = opt.ask(1)
        config = CS.Configuration(cs, values=trial["config"])  # ConfigSpace accepts it
        opt.tell(trial["id"], cost(dict(config)))
        if i == 9:
            first_best = opt.incumbent["cost"]
    assert opt.incumbent["cost"] < first_best
    assert opt.incumbent["config"]["kind"] == "b"
    back = opt.configspace()
    assert set(back) == {"x", "k", "kind"}


def test_optimizer_starts_from_a_portfolio_and_refuses_bad_status():
    space = mpcfolio.model_space(["ARX", "SINDy"])
    members = [{"model": "ARX", "ARX:history": 7}, {"model": "SINDy"}]
    opt = mpcfolio.Optimizer(space, seed=0, init=members)
    first = opt.ask(2)
    assert first[0]["config"] == {"model": "ARX", "ARX:history": 7}
    assert first[1]["config"]["model"] == "SINDy"
    with pytest.raises(mpcfolio.Error, match="status"):
        opt.tell(first[0]["id"], 1.0, status="great")
    opt.tell(first[0]["id"], None, status="crashed")
    assert opt.trials[0]["status"] == "crashed"


# ---- controllers ----------------------------------------------------------------------------

PAPER_ILQR = ROOT / "examples" / "controllers" / "cartpole-paper-ilqr.json"


@needs_bin
def test_controller_evaluate_equals_control_eval(tmp_path):
    ctrl = mpcfolio.Controller.from_file(PAPER_ILQR)
    score, trajectory = ctrl.evaluate()
    out = json.loads(cli("control", "eval", "--controller", PAPER_ILQR, "-o",
                         tmp_path / "e.npz", "--json"))
    assert score == out["episodes"][0]["score"]
    assert trajectory["termination"] == "Steps" or out["episodes"][0]["infeasible"]
    assert trajectory["states"].shape == (201, 4)


def test_tune_control_passes_its_surrogate_settings(tmp_path, cartpole):
    run = mpcfolio.tune_control(
        "cartpole-swingup", cartpole, iters=2, models="arx", optimizers="ilqr",
        surrogate_iters=2, warm_start="none", bootstraps=1, surrogate_quantile=0.6, jobs=1,
        out=tmp_path / "run", extra_args=["--surrogate-models", "arx"], progress=False,
    )
    spec = json.loads((tmp_path / "run" / "run.json").read_text())["spec"]
    assert (spec["bootstraps"], spec["surrogate_quantile"]) == (1, 0.6)
    assert "warm_start" not in spec, "the reference protocol starts from no member"
    assert len(run.trials) == 2
    for t in run.trials:
        # Two surrogates (the tuned one and one bootstrap); the score is numpy's 0.6 quantile.
        scores = t["surrogate_scores"]
        assert len(scores) == 2
        assert t["score"] == pytest.approx(np.quantile(scores, 0.6))
    assert run.controller.optimizer == "iLQR"


def test_controller_steps_the_episode_evaluate_runs():
    ctrl = mpcfolio.Controller.from_file(PAPER_ILQR)
    _, trajectory = ctrl.evaluate()
    env = mpcfolio.gym.make("cartpole-swingup")
    obs, _ = env.reset(options={"task_start": True})
    ctrl.reset()
    for t in range(25):
        u = ctrl.step(obs)
        np.testing.assert_allclose(u, trajectory["controls"][t], rtol=1e-9, atol=1e-12)
        obs, *_ = env.step(u)


# ---- plugins and the command line -----------------------------------------------------------


@needs_bin
def test_plugins_table_is_the_command_lines():
    rows = [json.loads(line) for line in cli("plugins", "list", "--json").splitlines()]
    assert mpcfolio.plugins() == rows


def test_python_dash_m_runs_the_command_line():
    out = subprocess.run([sys.executable, "-m", "mpcfolio", "--version"], capture_output=True,
                         text=True)
    assert out.returncode == 0 and "mpcfolio" in out.stdout
    bad = subprocess.run([sys.executable, "-m", "mpcfolio", "tune", "model"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--data" in bad.stderr


def test_load_plugins_works_after_import(tmp_path):
    # A fresh interpreter: importing the package (and registering its environments) must not
    # load the plugin libraries yet.
    code = ("import sys, mpcfolio; mpcfolio.load_plugins(sys.argv[1]); "
            "print(len(mpcfolio.plugins()))")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                         text=True)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) > 100


def test_load_plugins_after_loading_says_so(tmp_path):
    mpcfolio.plugins()
    with pytest.raises(mpcfolio.PluginError, match="once per process"):
        mpcfolio.load_plugins(tmp_path)


def test_help_shows_docstrings():
    assert "portfolio" in mpcfolio.tune_model.__doc__
    assert "Dataset" in mpcfolio.__doc__
    assert mpcfolio.Model.__doc__ and mpcfolio.Optimizer.__doc__


# ---- Gymnasium ------------------------------------------------------------------------------

gym = pytest.importorskip("gymnasium")


@pytest.mark.parametrize("name", ["pendulum-swingup", "cartpole-swingup", "Hopper",
                                  "HopperBigThigh"])
def test_environments_pass_gymnasiums_checker(name):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(f"mpcfolio/{name}-v0").unwrapped
    check_env(env, skip_render_check=True)


def test_reward_sum_is_the_task_score():
    env = mpcfolio.gym.make("Hopper")
    env.reset(seed=1)
    total, steps = 0.0, 0
    while True:
        _, r, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        total += r
        steps += 1
        if terminated or truncated:
            break
    assert truncated and steps == env.max_steps
    assert info["score"] == pytest.approx(200.0 - total, rel=1e-12)


def test_threshold_task_rewards_sum_to_minus_the_seconds_outside():
    env = mpcfolio.gym.make("pendulum-swingup")
    env.reset(options={"task_start": True})
    total = 0.0
    for _ in range(env.max_steps):
        _, r, terminated, truncated, info = env.step(np.zeros(1))
        total += r
    assert truncated and not terminated
    assert info["score"] == pytest.approx(-total, abs=1e-9)


def test_resets_are_seeded():
    env = mpcfolio.gym.make("Walker2d")
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert "mpcfolio/Walker2d-v0" in gym.registry


def test_observations_replay_rust_stepping_bit_for_bit():
    data = mpcfolio.generate("Hopper", trajs=2, steps=30, seed=9)
    env = mpcfolio.gym.make("Hopper")
    for states, controls in data.trajectories():
        env.reset(seed=0)
        env._x = states[0].copy()  # the recorded initial state
        for t in range(len(states) - 1):
            obs, *_ = env.step(controls[t])
            np.testing.assert_array_equal(obs, states[t + 1])


# One thread (the caller's alone), the caller and one stepping thread (shares of 2 and 1),
# and one environment per thread.
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_vector_env_steps_as_single_envs_do(threads):
    vec = mpcfolio.gym.make_vec("HalfCheetah", 3, threads=threads)
    assert vec.num_envs == 3 and vec._vec.threads == threads
    obs, _ = vec.reset(seed=[4, 5, 6])
    singles = [mpcfolio.gym.make("HalfCheetah") for _ in range(3)]
    for i, env in enumerate(singles):
        first, _ = env.reset(seed=4 + i)
        np.testing.assert_array_equal(obs[i], first)
    rng = np.random.default_rng(1)
    for _ in range(10):
        actions = rng.uniform(-1, 1, size=vec.action_space.shape)
        obs, rewards, term, trunc, _ = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, *_ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r
    assert not term.any() and not trunc.any()


def test_vector_env_resets_finished_episodes_in_the_same_step():
    vec = mpcfolio.gym.make_vec("pendulum-swingup", 2)
    vec.reset(seed=0, options={"task_start": True})
    for t in range(vec.max_steps):
        obs, _, term, trunc, infos = vec.step(np.zeros((2, 1)))
    assert trunc.all() and not term.any()
    assert np.allclose(infos["score"], 10.0) and infos["_final_obs"].all()
    np.testing.assert_array_equal(obs[0], [3.1, 0.0])


def test_a_users_urdf_is_an_environment():
    from gymnasium.utils.env_checker import check_env

    env = mpcfolio.gym.from_urdf(ROOT / "fuzz" / "corpus" / "urdf" / "acrobot.urdf",
                                 controls=["elbow"], control_bounds=(-5.0, 5.0))
    assert env.control_names == ["elbow"] and env.action_space.high[0] == 5.0
    check_env(env, skip_render_check=True)
    with pytest.raises(mpcfolio.Error, match="knee"):
        mpcfolio.gym.from_urdf(ROOT / "fuzz" / "corpus" / "urdf" / "acrobot.urdf",
                               controls=["knee"])


def test_bad_arrays_are_data_errors_naming_the_argument(arx_run):
    model = arx_run.model
    d = model.state_dim
    with pytest.raises(mpcfolio.DataError, match=r"states: shape \(2, 1\); expected \(rows, "):
        model.predict(np.zeros((2, 1)), np.zeros((2, 1)))
    with pytest.raises(mpcfolio.DataError, match="controls: shape"):
        model.predict(np.zeros((2, d)), np.zeros((3, 1)))
    bad = np.zeros((2, d))
    bad[1, 0] = np.nan
    with pytest.raises(mpcfolio.DataError, match="states: row 1, column 0 is NaN"):
        model.predict(bad, np.zeros((2, 1)))
    with pytest.raises(mpcfolio.DataError, match="state"):
        model.jacobians(["a"] * d, [0.0])
    # Other dtypes and layouts are converted, not refused.
    ints = np.zeros((2, d), dtype=np.int32)
    np.testing.assert_array_equal(model.predict(ints, np.zeros((2, 1))),
                                  model.predict(np.zeros((2, d)), np.zeros((2, 1))))


def test_an_unknown_environment_names_the_closest():
    with pytest.raises(mpcfolio.PluginError, match="closest: Hopper"):
        mpcfolio.gym.make("Hoper")


def test_the_quickstart_runs(tmp_path):
    script = ROOT / "examples" / "python" / "quickstart.py"
    out = subprocess.run([sys.executable, str(script), "--quick", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "test RMSE at horizon 20" in out.stdout and "score" in out.stdout
    nb = json.loads((ROOT / "examples" / "python" / "quickstart.ipynb").read_text())
    assert nb["nbformat"] == 4 and any("tune_model" in "".join(c["source"]) for c in nb["cells"])
