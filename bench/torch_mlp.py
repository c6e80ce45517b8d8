"""PyTorch twin of `sift bench nn`: the same networks, batch, loss and optimiser, on the CPU.

usage: python3 -m venv .venv-torch && .venv-torch/bin/pip install torch numpy
       .venv-torch/bin/python bench/torch_mlp.py [--threads 2] [--seconds 3] [--precision bf16]
With --precision bf16 the forward and backward run under torch.autocast("cpu", bfloat16) (oneDNN's
AMX kernels where the CPU has them), PyTorch's counterpart of `sift bench nn --precision bf16`.
Prints one JSON line per network with the same fields as `sift bench nn`. Not part of the tests.
"""
import argparse
import json
import time

import torch
from torch import nn


def mlp(inp, hidden, out, tanh_scale=None):
    layers, width = [], inp
    for h in hidden:
        layers += [nn.Linear(width, h), nn.BatchNorm1d(h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, out))
    net = nn.Sequential(*layers)
    if tanh_scale is None:
        return net
    return nn.Sequential(net, nn.Tanh(), Scale(tanh_scale))


class Scale(nn.Module):
    def __init__(self, s):
        super().__init__()
        self.s = s

    def forward(self, x):
        return self.s * x


class Classifier(nn.Module):
    """State encoder 512-512-256-128-18, action concatenated, predictor 128-128-2."""

    def __init__(self, obs_dim):
        super().__init__()
        self.encoder = mlp(obs_dim, [512, 512, 256, 128], 18)
        self.predictor = mlp(18 + 9, [128, 128], 2)

    def forward(self, x, a):
        return self.predictor(torch.cat([self.encoder(x), a], dim=1))

    def forward_paired(self, x_half, a):
        """The filter's default batch: the negatives keep their positive's state, so the encoder
        runs on the distinct half and its output is repeated (as `ConcatNet::forward_tiled`)."""
        e = self.encoder(x_half)
        return self.predictor(torch.cat([e.repeat(2, 1), a], dim=1))


def rate(seconds, step):
    for _ in range(3):
        step()
    t0 = time.perf_counter()
    n = 0
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    return n / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--obs-dim", type=int, default=139)
    p.add_argument("--precision", choices=["f32", "bf16"], default="f32")
    args = p.parse_args()
    bf16 = args.precision == "bf16"

    def autocast():
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16)
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    b, d = args.batch, args.obs_dim
    x = torch.rand(b, d) * 2 - 1
    a = torch.rand(b, 9) * 2 - 1
    labels = torch.arange(b) % 2
    targets = (torch.rand(b, 9) * 2 - 1) * 0.3

    def report(name, train, infer, macs):
        print(json.dumps({
            "net": name, "batch": b, "train_steps_per_s": train, "train_samples_per_s": train * b,
            "infer_samples_per_s": None if infer is None else infer * b, "forward_macs_per_sample": macs,
            "threads": torch.get_num_threads(), "torch": torch.__version__, "precision": args.precision,
        }), flush=True)

    net = Classifier(d)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=3e-3)
    ce = nn.CrossEntropyLoss()

    def train_step():
        opt.zero_grad(set_to_none=True)
        with autocast():
            loss = ce(net(x, a), labels)
        loss.backward()
        opt.step()

    net.train()
    train = rate(args.seconds, train_step)
    net.eval()
    with torch.no_grad(), autocast():
        infer = rate(args.seconds, lambda: net(x, a))
    macs = sum(m.in_features * m.out_features for m in net.modules() if isinstance(m, nn.Linear))
    report("classifier", train, infer, macs)

    net = Classifier(d)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, weight_decay=3e-3)
    x_half = x[: b // 2]

    def paired_step():
        opt.zero_grad(set_to_none=True)
        with autocast():
            loss = ce(net.forward_paired(x_half, a), labels)
        loss.backward()
        opt.step()

    net.train()
    train = rate(args.seconds, paired_step)
    report("classifier-paired", train, None, macs)

    for name, spec, out in (("bc", mlp(d, [512, 512, 256, 128], 9, 0.397), 9),
                            ("mlp-139-256-256-1", mlp(d, [256, 256], 1), 1)):
        opt = torch.optim.Adam(spec.parameters(), lr=1e-3)
        mse = nn.MSELoss()
        t = targets[:, :out]

        def step():
            opt.zero_grad(set_to_none=True)
            with autocast():
                loss = mse(spec(x).float(), t)
            loss.backward()
            opt.step()

        spec.train()
        train = rate(args.seconds, step)
        spec.eval()
        with torch.no_grad(), autocast():
            infer = rate(args.seconds, lambda: spec(x))
        macs = sum(m.in_features * m.out_features for m in spec.modules() if isinstance(m, nn.Linear))
        report(name, train, infer, macs)


if __name__ == "__main__":
    main()
