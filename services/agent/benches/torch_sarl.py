#!/usr/bin/env python3
"""PyTorch CPU reference for the agent's value network (services/agent/src/model.rs).

What it measures
----------------
The same SARL-style value network that `socialstar-agent` runs (model.rs, default widths),
written out in PyTorch eager mode and timed on ONE CPU thread by default:

1. Decision forward pass: V for a batch of 81 states and of 80 states (one per candidate
   action of the lookahead), each with n pedestrians, all real (the mask is all ones, but the
   masked mean and masked softmax are computed exactly as the Rust model does). Runs under
   `torch.inference_mode()`. Only the network is timed: building the feature tensors and the
   lookahead expansion (which the Rust `decision_*` criterion benches include) are not.
2. One training step at batch 64 x n pedestrians: target-net forward on the next states
   (no grad), online forward on the states, y = r*reward_scale + discount*V_target,
   MSE loss, backward, Adam step (lr 1e-4, betas 0.9/0.999, eps 1e-8, no weight decay;
   candle's AdamW with weight_decay 0 is the same update). No gradient clipping (the default
   `dqn.grad_clip = 0`).

For each pedestrian count (5, 7, 10 by default) it prints the median, p10 and p90 over many
repetitions after a warm-up, in milliseconds, together with the torch version, the thread
count and the load average. Copy the table into BENCHMARKS.md with the machine's CPU model
(`lscpu`) and the load at measuring time.

Architecture (must stay identical to model.rs)
----------------------------------------------
x_i = [robot(6), human_i(5)]
e_i = mlp1(x_i)          11 -> 150 -> 100, ReLU after each layer including the last
f_i = mlp2(e_i)          100 -> 100 -> 50, ReLU between, none at the end
m   = masked mean of e_i over the real pedestrians (count clamped to >= 1)
a_i = attention([e_i, m]) 200 -> 100 -> 100 -> 1, ReLU between
w   = masked softmax of a (masked entries weigh 0; a row with no pedestrian is all zeros)
V   = head([robot, sum_i w_i f_i])  56 -> 150 -> 100 -> 100 -> 1, ReLU between
Weights use PyTorch's default nn.Linear init (uniform +-1/sqrt(fan_in)), as the Rust
`Network::new` does; timings do not depend on the values.

Install
-------
Only PyPI is reachable from the project's machines, so the usual
`pip install torch --index-url https://download.pytorch.org/whl/cpu` is NOT available here.
Install the PyPI wheel instead:

    pip install torch

On Linux x86_64 the PyPI wheel is the CUDA build and pulls the nvidia-* runtime wheels
(several GB); it runs on the CPU without a GPU and that is all this script uses.

Run
---
    python3 services/agent/benches/torch_sarl.py [--humans 5 7 10] [--threads 1]

Measure on a quiet machine (1-minute load well below the core count); the script prints
/proc/loadavg before and after so the figures can be judged.
"""

import argparse
import gc
import os
import platform
import sys
import time
import warnings

ROBOT_DIM = 6
HUMAN_DIM = 5


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--humans", type=int, nargs="+", default=[5, 7, 10], help="pedestrian counts (default 5 7 10)")
    p.add_argument("--threads", type=int, default=1, help="intra-op threads (default 1)")
    p.add_argument("--decision-states", type=int, nargs="+", default=[81, 80], help="decision batch sizes")
    p.add_argument("--batch", type=int, default=64, help="training batch size (default 64)")
    p.add_argument("--warmup", type=int, default=200, help="untimed repetitions first (default 200)")
    p.add_argument("--reps-forward", type=int, default=3000, help="timed decision repetitions (default 3000)")
    p.add_argument("--reps-train", type=int, default=1000, help="timed training-step repetitions (default 1000)")
    p.add_argument("--reward-scale", type=float, default=0.01, help="r scale in the TD target (default 0.01)")
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args()


ARGS = parse_args()
if ARGS.threads < 1:
    sys.exit("--threads must be >= 1")
# Thread pools read these when the library loads: set them before importing torch.
for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[var] = str(ARGS.threads)

# torch warns at import when NumPy is absent; this script does not use NumPy.
warnings.filterwarnings("ignore", message="Failed to initialize NumPy")
try:
    import torch
    from torch import nn
except ImportError:
    sys.exit("torch is not installed: `pip install torch` (from PyPI; see the header of this file)")

torch.set_num_threads(ARGS.threads)
try:
    torch.set_num_interop_threads(1)
except RuntimeError:
    pass


class Mlp(nn.Module):
    """Linear layers with ReLU between them (and after the last if `last_relu`)."""

    def __init__(self, inp, widths, last_relu):
        super().__init__()
        layers = []
        width = inp
        for w in widths:
            layers.append(nn.Linear(width, w))
            width = w
        self.layers = nn.ModuleList(layers)
        self.last_relu = last_relu

    def forward(self, x):
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < last or self.last_relu:
                x = torch.relu(x)
        return x


def masked_softmax(scores, mask):
    """Softmax over the last axis restricted to mask == 1; an empty row gives all zeros."""
    shifted = scores * mask + (mask - 1.0) * 1e9
    mx = shifted.amax(dim=-1, keepdim=True)
    e = torch.exp(shifted - mx) * mask
    s = e.sum(dim=-1, keepdim=True).clamp(min=1.0)
    return e / s


class ValueNet(nn.Module):
    def __init__(self, embed=(150, 100), feature=(100, 50), attention=(100, 100), head=(150, 100, 100)):
        super().__init__()
        self.embed_dim = embed[-1]
        self.feature_dim = feature[-1]
        self.mlp1 = Mlp(ROBOT_DIM + HUMAN_DIM, list(embed), True)
        self.mlp2 = Mlp(self.embed_dim, list(feature), False)
        self.attention = Mlp(2 * self.embed_dim, list(attention) + [1], False)
        self.head = Mlp(ROBOT_DIM + self.feature_dim, list(head) + [1], False)

    def forward(self, robot, humans, mask):
        """robot [B, 6], humans [B, n, 5], mask [B, n] -> V [B]."""
        b, n, _ = humans.shape
        if n == 0:
            attended = robot.new_zeros((b, self.feature_dim))
        else:
            s = robot.unsqueeze(1).expand(b, n, ROBOT_DIM)
            x = torch.cat([s, humans], dim=2).reshape(b * n, ROBOT_DIM + HUMAN_DIM)
            e = self.mlp1(x)  # [B*n, E]
            f = self.mlp2(e).reshape(b, n, self.feature_dim)
            e = e.reshape(b, n, self.embed_dim)
            m = mask.unsqueeze(2)  # [B, n, 1]
            count = mask.sum(dim=1, keepdim=True).clamp(min=1.0)  # [B, 1]
            mean = (e * m).sum(dim=1) / count  # [B, E]
            mean = mean.unsqueeze(1).expand(b, n, self.embed_dim)
            att_in = torch.cat([e, mean], dim=2).reshape(b * n, 2 * self.embed_dim)
            scores = self.attention(att_in).reshape(b, n)
            w = masked_softmax(scores, mask)  # [B, n]
            attended = (w.unsqueeze(2) * f).sum(dim=1)  # [B, F]
        joint = torch.cat([robot, attended], dim=1)
        return self.head(joint).squeeze(-1)


def states(b, n, gen):
    """Random features shaped like a StateBatch with every slot real."""
    robot = torch.randn(b, ROBOT_DIM, generator=gen)
    humans = torch.randn(b, n, HUMAN_DIM, generator=gen)
    mask = torch.ones(b, n)
    return robot, humans, mask


def percentile(sorted_xs, q):
    """Linear-interpolation percentile of an already sorted list, q in [0, 100]."""
    if len(sorted_xs) == 1:
        return sorted_xs[0]
    pos = (len(sorted_xs) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(sorted_xs) - 1)
    return sorted_xs[lo] + (sorted_xs[hi] - sorted_xs[lo]) * (pos - lo)


def timed(fn, warmup, reps):
    """Per-call wall times in ms (median, p10, p90) after `warmup` untimed calls."""
    for _ in range(warmup):
        fn()
    gc.collect()
    gc.disable()
    try:
        times = []
        clock = time.perf_counter_ns
        for _ in range(reps):
            t0 = clock()
            fn()
            times.append((clock() - t0) / 1e6)
    finally:
        gc.enable()
    times.sort()
    return percentile(times, 50), percentile(times, 10), percentile(times, 90)


def self_check():
    """The masked pieces behave as model.rs says before anything is timed."""
    scores = torch.tensor([[1.0, 2.0, 3.0], [0.5, -1.0, 7.0]])
    mask = torch.tensor([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    w = masked_softmax(scores, mask)
    ref = torch.softmax(torch.tensor([1.0, 2.0]), dim=0)
    assert torch.allclose(w[0, :2], ref) and w[0, 2] == 0.0, w
    assert torch.all(w[1] == 0.0), w
    net = ValueNet()
    assert sum(p.numel() for p in net.parameters()) == 96202
    r, h, _ = states(3, 4, torch.Generator().manual_seed(1))
    m = torch.tensor([[1.0, 1.0, 0.0, 0.0], [0.0] * 4, [1.0] * 4])
    v = net(r, h, m)
    assert v.shape == (3,) and torch.isfinite(v).all()
    # Padding never changes V: row 0 with its two real pedestrians only gives the same value.
    v0 = net(r[:1], h[:1, :2], m[:1, :2])
    assert torch.allclose(v[0], v0[0], atol=1e-6)
    # No pedestrian: the attended feature is 0.
    ve = net(r[1:2], h[1:2, :0], m[1:2, :0])
    assert torch.allclose(v[1], ve[0], atol=1e-6)


def loadavg():
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "n/a"


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def main():
    a = ARGS
    torch.manual_seed(a.seed)
    self_check()
    print(f"torch {torch.__version__} | python {platform.python_version()} | CPU: {cpu_model()}")
    print(
        f"threads: torch.get_num_threads()={torch.get_num_threads()} interop={torch.get_num_interop_threads()} "
        f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} MKL_NUM_THREADS={os.environ['MKL_NUM_THREADS']}"
    )
    print(
        f"warmup {a.warmup}, reps {a.reps_forward} (decision) / {a.reps_train} (train step); "
        f"loadavg at start: {loadavg()}"
    )
    print()
    print("| humans | benchmark | median ms | p10 ms | p90 ms |")
    print("| ---: | --- | ---: | ---: | ---: |")
    gen = torch.Generator().manual_seed(a.seed)
    for n in a.humans:
        online = ValueNet()
        target = ValueNet()
        target.load_state_dict(online.state_dict())
        for p in target.parameters():
            p.requires_grad_(False)

        for b in a.decision_states:
            robot, humans, mask = states(b, n, gen)

            def decide():
                with torch.inference_mode():
                    return online(robot, humans, mask)

            med, p10, p90 = timed(decide, a.warmup, a.reps_forward)
            print(f"| {n} | decision forward, {b} states | {med:.3f} | {p10:.3f} | {p90:.3f} |", flush=True)

        opt = torch.optim.Adam(online.parameters(), lr=1e-4, betas=(0.9, 0.999), eps=1e-8, weight_decay=0.0)
        s = states(a.batch, n, gen)
        s_next = states(a.batch, n, gen)
        rewards = torch.randn(a.batch, generator=gen)
        discounts = torch.rand(a.batch, generator=gen) * 0.1 + 0.9
        discounts[:: 8] = 0.0  # some terminal transitions
        scale = a.reward_scale

        def train_step():
            with torch.no_grad():
                y = rewards * scale + discounts * target(*s_next)
            v = online(*s)
            loss = (v - y).pow(2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            return loss

        med, p10, p90 = timed(train_step, a.warmup, a.reps_train)
        print(f"| {n} | train step, batch {a.batch} | {med:.3f} | {p10:.3f} | {p90:.3f} |", flush=True)
    print()
    print(f"loadavg at end: {loadavg()}")


if __name__ == "__main__":
    main()
