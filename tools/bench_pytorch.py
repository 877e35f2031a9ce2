#!/usr/bin/env python3
"""PyTorch CPU baseline for `cargo xtask bench-completion`: the same TransSC (TMLP or PointNet
encoder, manifold decoder with flat seeds, the paper's sizes unless told otherwise), the same
shapes and the same thread count, printing ONE JSON object on stdout:

    {"train_step_s": …, "infer_s": …, "peak_rss_mb": …, …extra keys}

- train_step_s: median seconds of one training step at --batch (forward in training mode,
  Chamfer-L2 loss, backward, Adam), after --warmup steps.
- infer_s: median seconds of one evaluation-mode forward pass (torch.no_grad) at --batch.
- peak_rss_mb: peak resident memory (VmHWM, MiB) of a process that runs training steps at
  --mem-batch (default 16).
- infer_peak_rss_mb: VmHWM of a process that only runs inference at --batch.
- train_peak_rss_mb: VmHWM of the process that timed the training steps at --batch.
- train_step_cpu_s, infer_cpu_s: median CPU seconds (all threads, user + system) of the same
  steps: on a machine other jobs are loading, these move much less than wall time.

Each phase runs in its own child process, so each peak is that phase's own. The loss is
Chamfer-L2 (squared distances, each direction a mean, summed; mean over the batch), as
`completion::Loss::ChamferL2`: PyTorch has no CPU EMD, so both sides compare the network, not
the loss. Its pairwise matrix is `torch.cdist`, `[batch, n, n]`.

The model is written channels-last (Linear over `[batch·points, c]` and BatchNorm1d over those
rows, which is Conv1d(k=1) + BatchNorm1d), and the decoder's first layer is computed as our
engine does it, `W_z·z` once per cloud plus `W_s·s` per point, so the baseline does the same
arithmetic, not AtlasNet's concatenation.

Usage: python3 tools/bench_pytorch.py [--batch 8] [--points 2048] [--threads 2] [--steps 5]
"""

import argparse
import json
import statistics
import subprocess
import sys
import time

import torch
from torch import nn


def vm_hwm_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("/proc/self/status has no VmHWM")


class PointLayer(nn.Module):
    def __init__(self, c_in, c_out, bn=True):
        super().__init__()
        self.linear = nn.Linear(c_in, c_out)
        self.bn = nn.BatchNorm1d(c_out) if bn else None

    def forward(self, x):  # [rows, c_in]
        x = self.linear(x)
        return self.bn(x) if self.bn is not None else x


class MhsaBlock(nn.Module):
    """Post-norm transformer encoder layer, dropout on the two residual branches."""

    def __init__(self, d, heads, d_ff, p):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, heads, batch_first=True)
        self.norm1 = nn.LayerNorm(d)
        self.linear1 = nn.Linear(d, d_ff)
        self.linear2 = nn.Linear(d_ff, d)
        self.norm2 = nn.LayerNorm(d)
        self.drop1 = nn.Dropout(p)
        self.drop2 = nn.Dropout(p)

    def forward(self, x):  # [batch, points, d]
        z = self.self_attn(x, x, x, need_weights=False)[0]
        a = self.norm1(x + self.drop1(z))
        return self.norm2(a + self.drop2(self.linear2(torch.relu(self.linear1(a)))))


class Encoder(nn.Module):
    def __init__(self, kind, point, latent, heads, d_ff, p):
        super().__init__()
        self.kind = kind
        widths = [3] + point
        if kind == "pointnet":
            widths = widths + [latent]
        self.front = nn.ModuleList(PointLayer(a, b) for a, b in zip(widths[:-1], widths[1:]))
        if kind == "tmlp":
            self.block = MhsaBlock(point[-1], heads, d_ff, p)
            self.head = PointLayer(point[-1], latent)

    def forward(self, x):  # [batch, points, 3]
        b, n, _ = x.shape
        h = x.reshape(b * n, 3)
        for layer in self.front:
            h = torch.relu(layer(h))
        if self.kind == "tmlp":
            h = self.block(h.reshape(b, n, -1)).reshape(b * n, -1)
            h = torch.relu(self.head(h))
        return h.reshape(b, n, -1).max(dim=1).values


class Surface(nn.Module):
    def __init__(self, latent, seed_dim, widths):
        super().__init__()
        w0, w1, w2 = widths
        self.w_latent = nn.Linear(latent, w0)
        self.w_seed = nn.Linear(seed_dim, w0, bias=False)
        self.bn1 = nn.BatchNorm1d(w0)
        self.rest = nn.ModuleList([PointLayer(w0, w1), PointLayer(w1, w2)])
        self.out = nn.Linear(w2, 3)

    def forward(self, latent, seeds):  # [batch, L], [batch, p, sd]
        b, p, _ = seeds.shape
        h = self.w_latent(latent).unsqueeze(1) + self.w_seed(seeds)
        h = torch.relu(self.bn1(h.reshape(b * p, -1)))
        for layer in self.rest:
            h = torch.relu(layer(h))
        return torch.tanh(self.out(h)).reshape(b, p, 3)


class TransSc(nn.Module):
    def __init__(self, a):
        super().__init__()
        self.encoder = Encoder(a.encoder, a.point, a.latent, a.heads, a.feed_forward, a.dropout)
        self.surfaces = nn.ModuleList(
            Surface(a.latent, 2, a.decoder_widths) for _ in range(a.surfaces)
        )
        self.per_surface = a.output_points // a.surfaces

    def forward(self, x):
        latent = self.encoder(x)
        b = x.shape[0]
        parts = [
            s(latent, torch.rand(b, self.per_surface, 2, dtype=x.dtype)) for s in self.surfaces
        ]
        return torch.cat(parts, dim=1)


def chamfer_l2(pred, target):
    d2 = torch.cdist(pred, target).pow(2)
    return (d2.min(dim=2).values.mean(dim=1) + d2.min(dim=1).values.mean(dim=1)).mean()


def sphere(n, gen):
    z = torch.rand(n, generator=gen) * 2 - 1
    phi = torch.rand(n, generator=gen) * 6.2831855
    s = torch.sqrt(1 - z * z)
    return torch.stack([s * torch.cos(phi), s * torch.sin(phi), z], dim=1)


def data(batch, points, output_points):
    gen = torch.Generator().manual_seed(1)
    partial = sphere(batch * points, gen).reshape(batch, points, 3)
    partial[..., 2] = partial[..., 2].abs()
    complete = sphere(batch * output_points, gen).reshape(batch, output_points, 3)
    return partial, complete


def phase(a):
    """One measurement in this process; prints its JSON line."""
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    model = TransSc(a)
    batch = a.mem_batch if a.phase == "train-mem" else a.batch
    partial, complete = data(batch, a.points, a.output_points)
    times, cpu = [], []
    if a.phase in ("train", "train-mem"):
        model.train()
        opt = torch.optim.Adam(model.parameters(), lr=1e-4)
        steps = 2 if a.phase == "train-mem" else a.steps
        for i in range(a.warmup + steps):
            t, c = time.perf_counter(), time.process_time()
            opt.zero_grad(set_to_none=True)
            loss = chamfer_l2(model(partial), complete)
            loss.backward()
            opt.step()
            if i >= a.warmup:
                times.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
    else:
        model.eval()
        with torch.no_grad():
            for i in range(a.warmup + a.steps):
                t, c = time.perf_counter(), time.process_time()
                model(partial)
                if i >= a.warmup:
                    times.append(time.perf_counter() - t)
                    cpu.append(time.process_time() - c)
    print(
        json.dumps(
            {
                "seconds": statistics.median(times),
                "cpu_seconds": statistics.median(cpu),
                "peak_rss_mb": vm_hwm_mb(),
            }
        )
    )


def child(a, name):
    args = [sys.executable, __file__] + sys.argv[1:] + ["--phase", name]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--points", type=int, default=2048, help="input points per cloud")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5, help="timed steps per phase (median)")
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--mem-batch", type=int, default=16, help="batch of the peak-memory phase")
    ap.add_argument("--no-mem", action="store_true", help="skip the batch-16 memory phase")
    ap.add_argument("--encoder", choices=["tmlp", "pointnet"], default="tmlp")
    ap.add_argument("--surfaces", type=int, default=16)
    ap.add_argument("--output-points", type=int, default=2048)
    ap.add_argument("--point", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--latent", type=int, default=1024)
    ap.add_argument("--heads", type=int, default=8)
    ap.add_argument("--feed-forward", type=int, default=256)
    ap.add_argument("--dropout", type=float, default=0.1)
    ap.add_argument("--decoder-widths", type=int, nargs=3, default=[1026, 513, 256])
    ap.add_argument("--phase", choices=["train", "infer", "train-mem"], help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.output_points % a.surfaces:
        ap.error("--output-points must be a multiple of --surfaces")
    if a.phase:
        phase(a)
        return
    train = child(a, "train")
    infer = child(a, "infer")
    result = {
        "train_step_s": train["seconds"],
        "infer_s": infer["seconds"],
        "peak_rss_mb": None,
        "train_step_cpu_s": train["cpu_seconds"],
        "infer_cpu_s": infer["cpu_seconds"],
        "infer_peak_rss_mb": infer["peak_rss_mb"],
        "train_peak_rss_mb": train["peak_rss_mb"],
        "batch": a.batch,
        "points": a.points,
        "mem_batch": a.mem_batch,
        "threads": a.threads,
        "encoder": a.encoder,
        "loss": "chamfer_l2",
        "torch": torch.__version__,
    }
    if not a.no_mem:
        result["peak_rss_mb"] = child(a, "train-mem")["peak_rss_mb"]
    print(json.dumps(result))


if __name__ == "__main__":
    main()
