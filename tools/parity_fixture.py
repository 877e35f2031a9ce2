#!/usr/bin/env python3
"""Writes crates/completion/tests/fixtures/parity.safetensors: a PyTorch reference of a tiny
TransSC (both encoders) with fixed weights, one training-mode forward pass, the Chamfer-L2 and
EMD losses, every parameter gradient, the BatchNorm running statistics after the pass, the
parameters after one Adam step, and an evaluation-mode forward pass.

Run by hand (not in CI), from the repository root:

    python3 tools/parity_fixture.py            # writes the fixture
    cargo test -p transsc-completion --test parity

The model is written from PyTorch modules (Conv1d with kernel 1 and BatchNorm1d over
`[batch, channels, points]`, nn.MultiheadAttention, nn.LayerNorm), in the layout AtlasNet and
PF-Net use, not from our Rust code's row-major buffers, so the two are independent. The maths
is computed in float64 from float32-representable weights and inputs (the reference is the
exact result; our engine runs in f32) and stored as float32.

Randomness is given, not drawn: the Rust forward pass draws dropout masks and decoder seed
points from the generator it is passed, through `rng.random::<f32>()`, which in rand 0.9 is
`(next_u32() >> 8) · 2⁻²⁴`. So this script draws a stream of u32 words, turns them into
the same floats, builds the masks (`u < p` drops, survivors scaled by `1/(1 − p)` in f32) and
flat seeds (`u` itself) from them in the order the Rust code draws, and stores the stream;
the Rust test replays it through an `RngCore` that returns these words in order.

Tensor names: `{variant}.param.{name}` / `{variant}.buffer.{name}` (initial values, under our
ParamStore's names: Conv1d weights squeezed to `[c_out, c_in]`), `{variant}.grad.{name}`,
`{variant}.buffer_after.{name}`, `{variant}.adam_after.{name}`, and `{variant}.{input, target,
rng_train, rng_eval, output, d_output, loss_chamfer_l2, emd_assignment, loss_emd, d_output_emd,
output_eval}`, for variant `tmlp` and `pointnet`.
"""

import argparse
import json
import os

import numpy as np
import torch
from safetensors.numpy import save_file
from torch import nn

BATCH = 2
POINTS = 64
TARGET_POINTS = 48
POINT_WIDTHS = [8, 16]
LATENT = 32
HEADS = 8
FEED_FORWARD = 24
DROPOUT = 0.1
SURFACES = 2
DECODER_WIDTHS = [24, 16, 8]
OUTPUT_POINTS = 32
SEED_DIM = 2  # SeedKind::Flat: U(0, 1)²
ADAM_LR = 1e-3  # nn::AdamConfig::default()
SEED_WEIGHT_SCALE = 8.0

DTYPE = torch.float32 if os.environ.get("PARITY_F32") else torch.float64


class RandomStream:
    """u32 words and the f32 uniforms rand 0.9 makes of them, in draw order."""

    def __init__(self, seed):
        self.gen = np.random.default_rng(seed)
        self.words = []

    def uniform(self, n):
        w = self.gen.integers(0, 2**32, size=n, dtype=np.uint32)
        self.words.append(w)
        return (w >> np.uint32(8)).astype(np.float32) * np.float32(2.0**-24)

    def dropout_mask(self, shape, p):
        u = self.uniform(int(np.prod(shape)))
        p32 = np.float32(p)
        keep = np.float32(1.0) / (np.float32(1.0) - p32)
        mask = np.where(u < p32, np.float32(0.0), keep).astype(np.float32)
        return torch.from_numpy(mask.reshape(shape)).to(DTYPE)

    def flat_seeds(self, batch, points):
        u = self.uniform(batch * points * SEED_DIM)
        return torch.from_numpy(u.reshape(batch, points, SEED_DIM)).to(DTYPE)

    def all_words(self):
        if not self.words:
            return np.zeros(0, dtype=np.uint32)
        return np.concatenate(self.words)


def conv_bn_relu(c_in, c_out):
    return nn.ModuleDict({"conv": nn.Conv1d(c_in, c_out, 1), "bn": nn.BatchNorm1d(c_out)})


class PointStack(nn.Module):
    """Conv1d(k=1) + BatchNorm1d + ReLU layers over `[batch, channels, points]`."""

    def __init__(self, widths, first_index):
        super().__init__()
        self.first_index = first_index
        self.layers = nn.ModuleList(
            conv_bn_relu(a, b) for a, b in zip(widths[:-1], widths[1:])
        )

    def forward(self, x):
        for layer in self.layers:
            x = torch.relu(layer["bn"](layer["conv"](x)))
        return x

    def named(self, prefix):
        out = {}
        for i, layer in enumerate(self.layers):
            idx = self.first_index + i
            out[f"{prefix}.conv{idx}"] = layer["conv"]
            out[f"{prefix}.bn{idx}"] = layer["bn"]
        return out


class MhsaBlock(nn.Module):
    """Post-norm transformer encoder layer with given dropout masks on the two residual
    branches (torch.nn.TransformerEncoderLayer's order of operations, minus its dropout inside
    the feed-forward, which the paper's Eq. 4 does not have)."""

    def __init__(self, d, heads, d_ff):
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d, heads, dropout=0.0, batch_first=True)
        self.norm1 = nn.LayerNorm(d, eps=1e-5)
        self.linear1 = nn.Linear(d, d_ff)
        self.linear2 = nn.Linear(d_ff, d)
        self.norm2 = nn.LayerNorm(d, eps=1e-5)

    def forward(self, a_in, mask1, mask2):
        z = self.self_attn(a_in, a_in, a_in, need_weights=False)[0]
        a_out = self.norm1(a_in + z * mask1)
        ff = self.linear2(torch.relu(self.linear1(a_out)))
        return self.norm2(a_out + ff * mask2)


class Encoder(nn.Module):
    def __init__(self, kind):
        super().__init__()
        self.kind = kind
        widths = [3] + POINT_WIDTHS
        if kind == "pointnet":
            self.front = PointStack(widths + [LATENT], 1)
        else:
            self.front = PointStack(widths, 1)
            d = POINT_WIDTHS[-1]
            self.mhsa = MhsaBlock(d, HEADS, FEED_FORWARD)
            self.head = PointStack([d, LATENT], len(widths))

    def forward(self, x, stream, train):
        # x: [batch, points, 3] → Conv1d layout [batch, 3, points].
        h = self.front(x.transpose(1, 2))
        if self.kind == "tmlp":
            tokens = h.transpose(1, 2)  # [batch, points, d]
            if train:
                mask1 = stream.dropout_mask(tokens.shape, DROPOUT)
                mask2 = stream.dropout_mask(tokens.shape, DROPOUT)
            else:
                mask1 = mask2 = torch.ones_like(tokens)
            tokens = self.mhsa(tokens, mask1, mask2)
            h = self.head(tokens.transpose(1, 2))
        return h.max(dim=2).values  # [batch, latent]

    def named(self):
        out = dict(self.front.named("encoder"))
        if self.kind == "tmlp":
            out["encoder.mhsa.self_attn"] = self.mhsa.self_attn
            for n in ["norm1", "linear1", "linear2", "norm2"]:
                out[f"encoder.mhsa.{n}"] = getattr(self.mhsa, n)
            out.update(self.head.named("encoder"))
        return out


class Surface(nn.Module):
    """AtlasNet's PointGenCon with the latent first in the concatenation (our layout)."""

    def __init__(self):
        super().__init__()
        w0, w1, w2 = DECODER_WIDTHS
        self.conv1 = nn.Conv1d(LATENT + SEED_DIM, w0, 1)
        self.bn1 = nn.BatchNorm1d(w0)
        self.conv2 = nn.Conv1d(w0, w1, 1)
        self.bn2 = nn.BatchNorm1d(w1)
        self.conv3 = nn.Conv1d(w1, w2, 1)
        self.bn3 = nn.BatchNorm1d(w2)
        self.conv4 = nn.Conv1d(w2, 3, 1)

    def forward(self, latent, seeds):
        # latent [batch, L], seeds [batch, p, 2] → [batch, p, 3]
        p = seeds.shape[1]
        x = torch.cat([latent.unsqueeze(2).expand(-1, -1, p), seeds.transpose(1, 2)], dim=1)
        x = torch.relu(self.bn1(self.conv1(x)))
        x = torch.relu(self.bn2(self.conv2(x)))
        x = torch.relu(self.bn3(self.conv3(x)))
        return torch.tanh(self.conv4(x)).transpose(1, 2)


class TransSc(nn.Module):
    def __init__(self, kind):
        super().__init__()
        self.encoder = Encoder(kind)
        self.surfaces = nn.ModuleList(Surface() for _ in range(SURFACES))

    def forward(self, x, stream, train):
        self.train(train)
        latent = self.encoder(x, stream, train)
        pps = OUTPUT_POINTS // SURFACES
        parts = [s(latent, stream.flat_seeds(x.shape[0], pps)) for s in self.surfaces]
        return torch.cat(parts, dim=1)

    def named(self):
        out = self.encoder.named()
        for k, s in enumerate(self.surfaces):
            for n in ["conv1", "bn1", "conv2", "bn2", "conv3", "bn3", "conv4"]:
                out[f"decoder.{k}.{n}"] = getattr(s, n)
        return out


def our_tensors(model):
    """(name → (parameter tensor or None, buffer tensor or None)) under ParamStore names."""
    params, buffers = {}, {}
    for prefix, m in model.named().items():
        if isinstance(m, nn.MultiheadAttention):
            params[f"{prefix}.in_proj_weight"] = m.in_proj_weight
            params[f"{prefix}.in_proj_bias"] = m.in_proj_bias
            params[f"{prefix}.out_proj.weight"] = m.out_proj.weight
            params[f"{prefix}.out_proj.bias"] = m.out_proj.bias
        elif isinstance(m, nn.BatchNorm1d):
            params[f"{prefix}.weight"] = m.weight
            params[f"{prefix}.bias"] = m.bias
            buffers[f"{prefix}.running_mean"] = m.running_mean
            buffers[f"{prefix}.running_var"] = m.running_var
        else:  # Conv1d, Linear, LayerNorm
            params[f"{prefix}.weight"] = m.weight
            params[f"{prefix}.bias"] = m.bias
    return params, buffers


def f32(t):
    """Our layout in float32: Conv1d's `[c_out, c_in, 1]` weights squeezed."""
    a = t.detach().to(torch.float64).cpu().numpy()
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    return np.ascontiguousarray(a.astype(np.float32))


def randomise(model, gen):
    """Weights off their defaults (non-zero biases, γ ≠ 1, running stats ≠ 0/1) so every
    tensor's role is exercised, all exactly float32-representable."""
    with torch.no_grad():
        params, buffers = our_tensors(model)
        for name, p in params.items():
            if name.endswith(".bias") or name.endswith("in_proj_bias"):
                p.copy_(torch.empty_like(p).uniform_(-0.2, 0.2, generator=gen))
            elif p.dim() == 1:  # BatchNorm / LayerNorm γ
                p.copy_(torch.empty_like(p).uniform_(0.6, 1.4, generator=gen))
            # Matrices keep PyTorch's default initialisation, except below.
        # The seed columns of each surface's first layer, scaled up: with two clouds, a
        # channel's batch variance would otherwise come mostly from the small seed term while
        # its values are dominated by the latent term, and BatchNorm's `x − mean` would cost
        # f32 five bits; this keeps the fixture well-conditioned for an f32 engine.
        for k in range(SURFACES):
            params[f"decoder.{k}.conv1.weight"][:, LATENT:] *= SEED_WEIGHT_SCALE
        for name, b in buffers.items():
            if name.endswith("running_mean"):
                b.copy_(torch.empty_like(b).uniform_(-0.2, 0.2, generator=gen))
            else:
                b.copy_(torch.empty_like(b).uniform_(0.5, 1.5, generator=gen))
        for t in list(params.values()) + list(buffers.values()):
            t.copy_(t.to(torch.float32).to(torch.float64))


def chamfer_l2(pred, target):
    """Loss::ChamferL2: per cloud mean_sq_pred_to_gt + mean_sq_gt_to_pred, mean over clouds."""
    d2 = ((pred[:, :, None, :] - target[:, None, :, :]) ** 2).sum(-1)
    return (d2.min(dim=2).values.mean(dim=1) + d2.min(dim=1).values.mean(dim=1)).mean()


def exact_assignment(pred, target):
    """Optimal bijection for the unsquared EMD of one cloud (Hungarian method, O(n³))."""
    cost = np.sqrt(((pred[:, None, :] - target[None, :, :]) ** 2).sum(-1))
    n = cost.shape[0]
    u, v = np.zeros(n + 1), np.zeros(n + 1)
    p, way = np.zeros(n + 1, dtype=int), np.zeros(n + 1, dtype=int)
    for i in range(1, n + 1):
        p[0], j0 = i, 0
        minv, used = np.full(n + 1, np.inf), np.zeros(n + 1, dtype=bool)
        while True:
            used[j0] = True
            i0, delta, j1 = p[j0], np.inf, 0
            for j in range(1, n + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j], way[j] = cur, j0
                    if minv[j] < delta:
                        delta, j1 = minv[j], j
            for j in range(n + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    assignment = np.zeros(n, dtype=np.int64)
    for j in range(1, n + 1):
        assignment[p[j] - 1] = j - 1
    return assignment


def sphere(gen, n):
    z = torch.empty(n, dtype=torch.float64).uniform_(-1, 1, generator=gen)
    phi = torch.empty(n, dtype=torch.float64).uniform_(0, 2 * np.pi, generator=gen)
    s = torch.sqrt(1 - z * z)
    return torch.stack([s * torch.cos(phi), s * torch.sin(phi), z], dim=1)


def variant(kind, seed, out):
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    model = TransSc(kind).to(torch.float64)
    randomise(model, gen)
    model = model.to(DTYPE)
    params, buffers = our_tensors(model)
    for n, t in params.items():
        out[f"{kind}.param.{n}"] = f32(t)
    for n, t in buffers.items():
        out[f"{kind}.buffer.{n}"] = f32(t)

    # A partial view (one hemisphere, shrunk) and a complete target, float32-exact.
    x = (sphere(gen, BATCH * POINTS).reshape(BATCH, POINTS, 3) * 0.8).abs() - 0.3
    target = sphere(gen, BATCH * TARGET_POINTS).reshape(BATCH, TARGET_POINTS, 3) * 0.7
    x, target = (t.to(torch.float32).to(DTYPE) for t in (x, target))
    out[f"{kind}.input"] = f32(x)
    out[f"{kind}.target"] = f32(target)

    stream = RandomStream(seed + 1000)
    pred = model(x, stream, train=True)
    pred.retain_grad()
    loss = chamfer_l2(pred, target)
    loss.backward()
    out[f"{kind}.rng_train"] = stream.all_words()
    out[f"{kind}.output"] = f32(pred)
    out[f"{kind}.loss_chamfer_l2"] = np.array([loss.item()], dtype=np.float64)
    out[f"{kind}.d_output"] = f32(pred.grad)
    for n, t in params.items():
        out[f"{kind}.grad.{n}"] = f32(t.grad)
    for n, t in buffers.items():
        out[f"{kind}.buffer_after.{n}"] = f32(t)

    # EMD of the same prediction against the first OUTPUT_POINTS target points (EMD needs
    # equal sizes) under the exact optimal bijection.
    emd_target = target[:, :OUTPUT_POINTS].detach()
    p_det = pred.detach().clone().requires_grad_(True)
    assign = np.stack(
        [exact_assignment(p_det[b].detach().numpy(), emd_target[b].numpy()) for b in range(BATCH)]
    )
    matched = torch.stack([emd_target[b, torch.from_numpy(assign[b])] for b in range(BATCH)])
    emd = (p_det - matched).norm(dim=2).mean(dim=1).mean()
    emd.backward()
    out[f"{kind}.emd_target"] = f32(emd_target)
    out[f"{kind}.emd_assignment"] = assign.astype(np.uint32)
    out[f"{kind}.loss_emd"] = np.array([emd.item()], dtype=np.float64)
    out[f"{kind}.d_output_emd"] = f32(p_det.grad)

    # Evaluation mode before the Adam step: the updated running statistics, no dropout, fresh
    # seeds.
    eval_stream = RandomStream(seed + 2000)
    with torch.no_grad():
        y = model(x, eval_stream, train=False)
    out[f"{kind}.rng_eval"] = eval_stream.all_words()
    out[f"{kind}.output_eval"] = f32(y)

    # One Adam step with nn::AdamConfig::default() on the Chamfer gradients.
    opt = torch.optim.Adam(list(params.values()), lr=ADAM_LR, betas=(0.9, 0.999), eps=1e-8)
    opt.step()
    for n, t in params.items():
        out[f"{kind}.adam_after.{n}"] = f32(t)
    return loss.item()


def check_block_against_torch_layer():
    """Our MhsaBlock with all-ones masks is torch.nn.TransformerEncoderLayer (post-norm, ReLU)
    with dropout 0: the re-implementation's order of operations is PyTorch's own."""
    torch.manual_seed(0)
    d = POINT_WIDTHS[-1]
    ours = MhsaBlock(d, HEADS, FEED_FORWARD).to(DTYPE)
    ref = nn.TransformerEncoderLayer(
        d, HEADS, FEED_FORWARD, dropout=0.0, batch_first=True, norm_first=False
    ).to(DTYPE)
    ref.load_state_dict(ours.state_dict())
    ref.eval()
    x = torch.randn(BATCH, 10, d, dtype=DTYPE)
    ones = torch.ones_like(x)
    err = (ours(x, ones, ones) - ref(x)).abs().max().item()
    assert err < 1e-12, f"MhsaBlock differs from TransformerEncoderLayer by {err}"


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    default = os.path.join(
        here, "..", "crates", "completion", "tests", "fixtures", "parity.safetensors"
    )
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=default, help="fixture path (default: %(default)s)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    check_block_against_torch_layer()
    out = {}
    losses = {kind: variant(kind, seed, out) for kind, seed in [("tmlp", 1), ("pointnet", 2)]}
    config = {
        "batch": BATCH,
        "points": POINTS,
        "target_points": TARGET_POINTS,
        "point_widths": POINT_WIDTHS,
        "latent": LATENT,
        "heads": HEADS,
        "feed_forward": FEED_FORWARD,
        "dropout": DROPOUT,
        "surfaces": SURFACES,
        "decoder_widths": DECODER_WIDTHS,
        "output_points": OUTPUT_POINTS,
        "seed": "flat",
        "adam_lr": ADAM_LR,
    }
    meta = {"config": json.dumps(config), "torch": torch.__version__}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    tmp = args.out + ".tmp"
    save_file(out, tmp, metadata=meta)
    os.replace(tmp, args.out)
    size = os.path.getsize(args.out)
    print(f"wrote {args.out}: {len(out)} tensors, {size} bytes; Chamfer-L2 losses {losses}")


if __name__ == "__main__":
    main()
