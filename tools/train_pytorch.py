#!/usr/bin/env python3
"""Trains the PyTorch reference TransSC the way `cargo xtask train` trains ours, for a
learning-speed comparison (README "Does our engine learn as fast as PyTorch?").

Same network (tools/bench_pytorch.py's TransSc: TMLP encoder, flat seeds, the config's sizes),
same data (a `build-dataset` directory: its `train` split, every pair moved into the
estimated frame of its partial with the normalisation our run measured, read from that run's
checkpoint), same loss (the paper's EMD: mean unsquared distance under the optimal bijection,
here exact by the Hungarian method, scipy's linear_sum_assignment; ours uses the auction
algorithm within epsilon of it), same optimiser and schedule (Adam, the config's rate, betas
and cosine decay), batch and step count, and the same validation (mean EMD and CD-L2 of the
same validation samples, scored in the stored units). What differs by construction:
parameter initialisation (PyTorch's defaults), the data order (numpy's shuffle of the same
seed), the FPS start point and the random streams of dropout and seeds.

Writes OUT/log.jsonl in our format ({step, loss, lr}, {step, val_emd, val_cd}).

Usage:
  python3 tools/train_pytorch.py --data DIR [--validation-data DIR] --config configs/X.toml \
      --normalisation-from RUN/checkpoint.safetensors --out OUT [--threads 1] [--max-steps N]
"""

import argparse
import json
import math
import pathlib
import sys
import time
import tomllib

import numpy as np
import torch
from safetensors import safe_open
from scipy.optimize import linear_sum_assignment

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from bench_pytorch import TransSc  # noqa: E402


class Dataset:
    def __init__(self, root):
        self.root = pathlib.Path(root)
        manifest = json.loads((self.root / "manifest.json").read_text())
        self.samples = manifest["samples"]
        self.shards = {}
        self.prepared = {}

    def split(self, name):
        return [i for i, s in enumerate(self.samples) if s["split"] == name]

    def cloud(self, i, half):
        s = self.samples[i]
        key = (s["shard"], half)
        if key not in self.shards:
            path = self.root / "shards" / f"{s['shard']}-{half}.npy"
            self.shards[key] = np.load(path, mmap_mode="r")
        return np.asarray(self.shards[key][s["index"]], dtype=np.float64)


def fps(points, n):
    """Farthest-point sampling from the first point (replication when too few)."""
    if len(points) <= n:
        reps = np.resize(np.arange(len(points)), n)
        return points[reps]
    chosen = np.zeros(n, dtype=np.int64)
    dist = np.linalg.norm(points - points[0], axis=1)
    for k in range(1, n):
        chosen[k] = int(np.argmax(dist))
        dist = np.minimum(dist, np.linalg.norm(points - points[chosen[k]], axis=1))
    return points[chosen]


def unit_sphere(points):
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    return center, np.linalg.norm(points - center, axis=1).max()


class Frames:
    """InferenceSettings::estimate with the checkpoint's scale ratio and centre offset."""

    def __init__(self, checkpoint):
        with safe_open(checkpoint, "np") as f:
            meta = f.metadata()
        self.ratio = float(meta["completion.scale_ratio"])
        self.offset = np.array(json.loads(meta["completion.center_offset"]), dtype=np.float64)

    def estimate(self, partial):
        center, scale = unit_sphere(partial)
        return center + self.offset * scale, scale * self.ratio


def batch(data, frames, indices, n_in, n_out):
    inputs, targets, frame = [], [], []
    for i in indices:
        # A pair's resampling is the same every epoch (ours: seeded by the sample), so once.
        key = (i, n_in, n_out)
        if key not in data.prepared:
            partial, complete = data.cloud(i, "partial"), data.cloud(i, "complete")
            c, s = frames.estimate(partial)
            data.prepared[key] = ((fps(partial, n_in) - c) / s, (fps(complete, n_out) - c) / s,
                                  (c, s))
        x, y, f = data.prepared[key]
        inputs.append(x)
        targets.append(y)
        frame.append(f)
    as_tensor = lambda xs: torch.tensor(np.stack(xs), dtype=torch.float32)  # noqa: E731
    return as_tensor(inputs), as_tensor(targets), frame


def emd_loss(pred, target):
    """Mean unsquared matched distance under the exact bijection; gradient through `pred`."""
    matched = []
    for p, t in zip(pred.detach().numpy(), target.numpy()):
        cost = np.linalg.norm(p[:, None, :] - t[None, :, :], axis=2)
        _, cols = linear_sum_assignment(cost)
        matched.append(t[cols])
    matched = torch.tensor(np.stack(matched))
    return (pred - matched).norm(dim=2).mean(dim=1).mean()


def chamfer_l2(p, t):
    d2 = ((p[:, None, :] - t[None, :, :]) ** 2).sum(axis=2)
    return d2.min(axis=1).mean() + d2.min(axis=0).mean()


def exact_emd(p, t):
    cost = np.linalg.norm(p[:, None, :] - t[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols].mean()


def validate(model, data, frames, indices, cfg):
    m = cfg["model"]
    model.eval()
    emd, cd = 0.0, 0.0
    with torch.no_grad():
        for k in range(0, len(indices), cfg["batch"]):
            chunk = indices[k:k + cfg["batch"]]
            x, y, frame = batch(data, frames, chunk, m["input_points"], m["output_points"])
            pred = model(x).numpy().astype(np.float64)
            for b, (c, s) in enumerate(frame):
                # Scored in the stored units, as ours.
                p = pred[b] * s + c
                t = y[b].numpy().astype(np.float64) * s + c
                emd += exact_emd(p, t)
                cd += chamfer_l2(p, t)
    model.train()
    return emd / len(indices), cd / len(indices)


def lr_at(opt_cfg, step):
    lr = opt_cfg["lr"]
    if opt_cfg.get("schedule", "constant") != "cosine":
        return lr
    t = min(step, opt_cfg["decay_steps"]) / opt_cfg["decay_steps"]
    return opt_cfg["lr_min"] + 0.5 * (lr - opt_cfg["lr_min"]) * (1 + math.cos(math.pi * t))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--validation-data")
    ap.add_argument("--config", required=True)
    ap.add_argument("--normalisation-from", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--max-steps", type=int)
    a = ap.parse_args()
    cfg = tomllib.loads(pathlib.Path(a.config).read_text())
    if cfg.get("augment"):
        sys.exit("the reference trains without [augment]; compare with a config that has none")
    m, o = cfg["model"], cfg["optimizer"]
    if m["architecture"] != "transsc" or m["encoder"] != "tmlp" or m["seeds"] != "flat":
        sys.exit("the reference is TransSC with the TMLP encoder and flat seeds")
    if cfg["loss"]["kind"] != "emd":
        sys.exit("the reference minimises the EMD")
    torch.set_num_threads(a.threads)
    torch.manual_seed(cfg["seed"])
    net_args = argparse.Namespace(
        encoder="tmlp", point=m["encoder_widths"], latent=m["latent"], heads=m["heads"],
        feed_forward=m["feed_forward"], dropout=m["dropout"], surfaces=m["surfaces"],
        decoder_widths=m["decoder_widths"], output_points=m["output_points"])
    model = TransSc(net_args)
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=o["lr"], betas=(o["beta1"], o["beta2"]),
                           eps=o["eps"], weight_decay=o["weight_decay"])
    data = Dataset(a.data)
    frames = Frames(a.normalisation_from)
    train = data.split("train")
    if a.validation_data:
        val_data = Dataset(a.validation_data)
        n = len(val_data.samples)
        take = min(cfg["validation_samples"] or n, n)
        val = [k * n // take for k in range(take)]
    else:
        val_data = data
        val = data.split("test")[: cfg["validation_samples"] or None]
    steps = a.max_steps if a.max_steps is not None else cfg["max_steps"]
    per_epoch = max(len(train) // cfg["batch"], 1)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "log.jsonl", "w")
    order, began = None, time.perf_counter()
    for step in range(steps):
        epoch = step // per_epoch
        if step % per_epoch == 0:
            order = np.random.default_rng([cfg["seed"], epoch]).permutation(train)
        first = (step % per_epoch) * cfg["batch"]
        idx = [order[k % len(order)] for k in range(first, first + cfg["batch"])]
        x, y, _ = batch(data, frames, idx, m["input_points"], m["output_points"])
        lr = lr_at(o, step)
        for g in opt.param_groups:
            g["lr"] = lr
        opt.zero_grad(set_to_none=True)
        loss = emd_loss(model(x), y)
        loss.backward()
        opt.step()
        log.write(json.dumps({"step": step + 1, "loss": loss.item(), "lr": lr}) + "\n")
        done = step + 1
        if done % cfg["validation_interval"] == 0 or done == steps:
            emd, cd = validate(model, val_data, frames, val, cfg)
            log.write(json.dumps({"step": done, "val_emd": emd, "val_cd": cd}) + "\n")
            log.flush()
            print(f"step {done}: validation EMD {emd:.5f}, CD-L2 {cd:.6f} "
                  f"({time.perf_counter() - began:.0f} s)", flush=True)
    log.close()


if __name__ == "__main__":
    main()
