"""The README's demo in Python: generate cart-pole data, tune a model on it, evaluate it on
held-out data, drive the paper's iLQR with it on the true dynamics, and plot the swing-up
(with matplotlib, when it is installed).

    python examples/python/quickstart.py [--iters 20] [--out DIR] [--quick]

`--quick` shrinks everything (a smoke test: seconds, not minutes).
"""

import argparse
import tempfile
from pathlib import Path

import mpcfolio

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--iters", type=int, default=20)
    p.add_argument("--out", default=None)
    p.add_argument("--quick", action="store_true")
    args = p.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="mpcfolio-quickstart-"))
    trajs, models, iters = (20, ["ARX", "SINDy"], 4) if args.quick else (100, "auto", args.iters)

    data = mpcfolio.generate("cartpole-swingup", trajs=trajs, steps=200, seed=100)
    test = mpcfolio.generate("cartpole-swingup", trajs=max(trajs // 5, 2), steps=200, seed=200)
    print(data)

    run = mpcfolio.tune_model(data, iters=iters, models=models, jobs=2, timeout=120, seed=0,
                              out=out / "tune")
    best = run.incumbent
    print(f"incumbent: {best['config']} (CV RMSE {best['score']:.4f}) in {len(run.trials)} trials")
    for h in (1, 5, 20):
        print(f"test RMSE at horizon {h}: {run.model.score(test, horizon=h)['rmse']:.4f}")

    controller = mpcfolio.Controller.from_file(
        ROOT / "examples" / "controllers" / "cartpole-paper-ilqr.json", model=run.path
    )
    score, trajectory = controller.evaluate()
    print(f"the paper's iLQR with the tuned model, on the true dynamics: score {score:.2f}")

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plot")
        return
    states = trajectory["states"]
    t = [i * data.dt for i in range(len(states))]
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for j, name in enumerate(trajectory["state_names"]):
        ax.plot(t, states[:, j], label=name)
    ax.set_xlabel("time (s)")
    ax.set_title(f"cart-pole under iLQR with the tuned model (score {score:.2f})")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "swingup.png", dpi=120)
    print(f"plot: {out / 'swingup.png'}")


if __name__ == "__main__":
    main()
