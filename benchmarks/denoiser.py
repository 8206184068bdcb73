"""Denoiser benchmark: prints a table of median timings of both networks' default configs.

    python benchmarks/denoiser.py [--repeats 5] [--batch 32] [--device cpu] [--threads 2]

Batch 32 with 64 object tokens of width 256 and 12 (padded) joints: one forward (no_grad), one
forward+backward (training step without the optimiser), 20 forwards (the network cost of one
DDIM-20 sampling) and a whole DDIM-20 sampling with batched classifier-free guidance (20 forwards
of batch 64), in fp32 and under bf16 autocast.

On a shared machine use `--threads 1`: when another process holds one of the two cores, two
OpenMP threads wait on each other at every barrier and timings swing by 10x or more.
"""

from __future__ import annotations

import argparse
import os

import torch

from timing import timed  # benchmarks/timing.py (the script's folder is on sys.path)

from chairs_gen.models.denoiser import Condition, PoseDenoiser, SceneDiffuserDenoiser
from chairs_gen.models.diffusion import ClassifierFreeGuidance, DDIMSampler, linear_schedule

OBJECT_TOKENS, OBJECT_DIM, JOINTS = 64, 256, 12


def make_condition(batch: int, device: torch.device) -> Condition:
    g = torch.Generator().manual_seed(0)
    condition = Condition(
        object_tokens=torch.randn(batch, OBJECT_TOKENS, OBJECT_DIM, generator=g),
        object_centres=torch.rand(batch, OBJECT_TOKENS, 3, generator=g),
        joint_values=torch.randn(batch, JOINTS, generator=g),
        joint_mask=torch.arange(JOINTS)[None].expand(batch, -1) < 4,
        joint_types=torch.randint(0, 4, (batch, JOINTS), generator=g),
        interaction=torch.randint(0, 15, (batch,), generator=g),
    )
    return condition.to(device)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=min(2, os.cpu_count() or 1))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    batch = args.batch
    condition = make_condition(batch, device)
    schedule = linear_schedule().to(device)
    t = torch.randint(0, schedule.num_steps, (batch,), generator=torch.Generator().manual_seed(1)).to(device)

    print(f"device {device}, {torch.get_num_threads()} threads, batch {batch}, "
          f"{OBJECT_TOKENS} object tokens x {OBJECT_DIM}, {JOINTS} joints; median ms")
    if device.type == "cpu":
        # A shared machine's speed varies: say how fast it was (docs: ~300 GFLOP/s fp32 when idle).
        a = torch.randn(1024, 1024)
        gemm_ms = timed(lambda: a @ a, 10)
        print(f"machine check: 1024^3 fp32 matmul {2 * 1024**3 / gemm_ms / 1e6:.0f} GFLOP/s")
    header = f"{'network':<24}{'params':>8}  {'measure':<36}{'fp32':>10}{'bf16':>10}"
    print(header)
    print("-" * len(header))
    torch.manual_seed(0)
    for model in (PoseDenoiser(), SceneDiffuserDenoiser()):
        model.to(device)
        config = model.config
        shape = (batch, config.num_tokens, config.token_dim)
        x_t = torch.randn(shape, device=device)
        sampler = DDIMSampler(schedule, steps=20)
        guided = ClassifierFreeGuidance(model, scale=2.5)

        @torch.no_grad()
        def forward():
            model(x_t, t, condition)

        def forward_backward():
            model(x_t, t, condition, drop_condition=t % 10 == 0).float().square().mean().backward()

        @torch.no_grad()
        def forwards_20():
            for _ in range(20):
                model(x_t, t, condition)

        def ddim_cfg():
            sampler.sample(guided, shape, condition, generator=torch.Generator(device).manual_seed(0))

        few = max(1, args.repeats // 2)  # the 20-step rows take 20x longer
        rows = [  # label, function, train mode, repeats, warmup runs
            ("forward", forward, False, args.repeats, 2),
            ("forward + backward", forward_backward, True, args.repeats, 2),
            ("20 forwards (DDIM-20 network cost)", forwards_20, False, few, 1),
            ("DDIM-20 sampling, batched CFG (2B)", ddim_cfg, False, few, 1),
        ]
        params = sum(p.numel() for p in model.parameters())
        for label, fn, train, repeats, warmup in rows:
            model.train(train)
            times = []
            for bf16 in (False, True):
                def run():
                    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                        fn()
                    sync()
                times.append(timed(run, repeats, warmup))
            model.zero_grad(set_to_none=True)
            print(f"{type(model).__name__:<24}{params / 1e6:>7.2f}M  {label:<36}{times[0]:>10.1f}{times[1]:>10.1f}")


if __name__ == "__main__":
    main()
