#!/usr/bin/env python3
"""PyTorch peer of mpcfolio's MLP trainer (plugins/sysid/benches/mlp_train.rs).

Trains AutoMPC's MLP set-up on the standardised arrays the Rust benchmark wrote (x.npy:
inputs [x, u], y.npy: standardised state changes): Linear -> [BatchNorm1d] -> activation per
hidden layer, a Linear output, float32 (AutoMPC's; --dtype float64 for the double trainer), Adam, SmoothL1Loss (beta = 1), batch 64 with
shuffling and the last partial batch kept, one CPU thread. Prints one JSON object per seed.

Modes:
  tensor      the fast way to write it: randperm + tensor indexing per batch
  dataloader  AutoMPC's way: torch DataLoader(shuffle=True) over a Dataset of numpy rows

Usage (normally run by the Rust benchmark):
  python bench/peers/torch_mlp.py --data DIR --epochs 20 --seeds 0,1,2 [--mode tensor]
Set up with scripts/setup-torch-peer.sh.
"""
import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch.utils.data import DataLoader, Dataset  # noqa: E402


class SimpleDataset(Dataset):
    """AutoMPC's dataset: numpy rows, collated into tensors by the DataLoader."""

    def __init__(self, x, y):
        self.x, self.y = x, y

    def __len__(self):
        return len(self.x)

    def __getitem__(self, idx):
        return self.x[idx], self.y[idx]


def network(n_in, n_out, hidden, nonlin, batchnorm, dtype):
    act = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh,
           "sigmoid": torch.nn.Sigmoid, "selu": torch.nn.SELU}[nonlin]
    layers, last = [], n_in
    for size in hidden:
        layers.append(torch.nn.Linear(last, size))
        if batchnorm:
            layers.append(torch.nn.BatchNorm1d(size))
        layers.append(act())
        last = size
    layers.append(torch.nn.Linear(last, n_out))
    return torch.nn.Sequential(*layers).to(dtype)


def run(args, seed, x_np, y_np):
    torch.manual_seed(seed)
    dtype = getattr(torch, args.dtype)
    net = network(x_np.shape[1], y_np.shape[1], args.hidden, args.nonlin, args.batchnorm, dtype)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    lossfun = torch.nn.SmoothL1Loss()
    x, y = torch.from_numpy(x_np).to(dtype), torch.from_numpy(y_np).to(dtype)
    rows = x.shape[0]
    loader = None
    if args.mode == "dataloader":
        rows_x, rows_y = x_np.astype(args.dtype), y_np.astype(args.dtype)
        loader = DataLoader(SimpleDataset(rows_x, rows_y), batch_size=args.batch, shuffle=True)
    net.train()
    epoch_loss, epoch_s = [], []
    start = time.perf_counter()
    for _ in range(args.epochs):
        t0 = time.perf_counter()
        total, batches = 0.0, 0
        if loader is not None:
            batches_iter = loader
        else:
            perm = torch.randperm(rows)
            batches_iter = ((x[idx], y[idx]) for idx in torch.split(perm, args.batch))
        for xb, yb in batches_iter:
            opt.zero_grad()
            loss = lossfun(net(xb), yb)
            loss.backward()
            opt.step()
            total += loss.item()
            batches += 1
        epoch_loss.append(total / batches)
        epoch_s.append(time.perf_counter() - t0)
    train_s = time.perf_counter() - start
    net.eval()
    with torch.no_grad():
        final = float(lossfun(net(x), y))
    return {
        "impl": "torch", "mode": args.mode, "seed": seed, "epochs": args.epochs,
        "rows": rows, "hidden": args.hidden, "nonlin": args.nonlin,
        "batchnorm": args.batchnorm, "lr": args.lr, "batch": args.batch, "dtype": args.dtype,
        "train_s": train_s, "samples_per_s": args.epochs * rows / train_s,
        "epoch_s": epoch_s, "epoch_loss": epoch_loss, "final_loss": final,
        "torch": torch.__version__, "threads": torch.get_num_threads(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True, help="directory with x.npy and y.npy")
    p.add_argument("--epochs", type=int, default=20)
    p.add_argument("--seeds", default="0", help="comma-separated seeds")
    p.add_argument("--hidden", default="128,128")
    p.add_argument("--nonlin", default="relu", choices=["relu", "tanh", "sigmoid", "selu"])
    p.add_argument("--batchnorm", action="store_true")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--mode", default="tensor", choices=["tensor", "dataloader"])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    args = p.parse_args()
    args.hidden = [int(h) for h in args.hidden.split(",")]
    torch.set_num_threads(args.threads)
    x = np.load(os.path.join(args.data, "x.npy"))
    y = np.load(os.path.join(args.data, "y.npy"))
    assert x.dtype == np.float64 and y.dtype == np.float64 and len(x) == len(y)
    for seed in (int(s) for s in args.seeds.split(",")):
        print(json.dumps(run(args, seed, x, y)), flush=True)


if __name__ == "__main__":
    sys.exit(main())
