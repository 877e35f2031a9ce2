"""Train a toy PyTorch point generator with transsc's CPU EMD (and Chamfer) losses.

A small MLP maps 2-D grid coordinates to 3-D points and learns to cover a torus by
minimising the auction EMD to 256 points sampled on it; no CUDA, no extension to compile.

    pip install ./crates/python torch
    python crates/python/examples/train_toy.py --steps 200
"""

import argparse
import math

import torch

from transsc.torch import ChamferLoss, EMDLoss


def torus(n, generator):
    u = torch.rand(n, generator=generator) * 2 * math.pi
    v = torch.rand(n, generator=generator) * 2 * math.pi
    r, tube = 0.1, 0.04  # metres
    return torch.stack(
        [(r + tube * v.cos()) * u.cos(), (r + tube * v.cos()) * u.sin(), tube * v.sin()], dim=1
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--points", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    torch.manual_seed(args.seed)
    generator = torch.Generator().manual_seed(args.seed)
    side = int(math.isqrt(args.points))
    grid = torch.stack(
        torch.meshgrid(torch.linspace(-1, 1, side), torch.linspace(-1, 1, side), indexing="ij"),
        dim=-1,
    ).reshape(-1, 2)
    model = torch.nn.Sequential(
        torch.nn.Linear(2, 64), torch.nn.ReLU(), torch.nn.Linear(64, 64), torch.nn.ReLU(),
        torch.nn.Linear(64, 3),
    )
    optimiser = torch.optim.Adam(model.parameters(), lr=3e-3)
    emd, chamfer = EMDLoss(eps=1e-4), ChamferLoss("l2")
    first = None
    for step in range(args.steps):
        target = torus(len(grid), generator)
        pred = model(grid) * 0.2
        loss = emd(pred, target)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        first = loss.item() if first is None else first
        if step % 20 == 0 or step == args.steps - 1:
            with torch.no_grad():
                cd = chamfer(pred, target).item()
            print(f"step {step:4d}  EMD {loss.item():.5f} m  CD-L2 {cd:.3e} m^2")
    print(f"initial EMD {first:.6f}")
    print(f"final EMD {loss.item():.6f}")


if __name__ == "__main__":
    main()
