"""Data parallelism with torchrun: process group setup, the per-rank share of each global batch.

`torchrun --nproc_per_node=N -m chairs_gen.train ...` sets RANK / WORLD_SIZE / LOCAL_RANK; without
them the run is a single process. The backend is gloo on CPU and NCCL on CUDA. Every rank walks
the same seeded order of global batches and takes its slice, so a resumed run and a run on a
different number of processes see the same samples in the same global batches.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import NoReturn

import numpy as np
import torch
import torch.distributed as dist


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        return self.rank == 0


def init_world(device: str | None = None) -> World:
    """Join the torchrun process group when there is one; pick the device (CUDA if available)."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    rank, local_rank = int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0"))
    if device is None:
        device = f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu"
    device = torch.device(device)
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if size > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo", rank=rank, world_size=size)
    return World(rank, size, local_rank, device)


def close_world(world: World) -> None:
    if world.size > 1 and dist.is_initialized():
        dist.destroy_process_group()


def epoch_batches(num_samples: int, global_batch: int, seed: int, epoch: int) -> np.ndarray:
    """(num_batches, global_batch) sample indices: a permutation seeded by (seed, epoch), the
    incomplete last batch dropped."""
    order = np.random.default_rng([seed, epoch]).permutation(num_samples)
    count = num_samples // global_batch
    return order[: count * global_batch].reshape(count, global_batch)


def rank_slice(world: World, batch_size: int) -> slice:
    return slice(world.rank * batch_size, (world.rank + 1) * batch_size)


def mean_over_ranks(values: dict[str, float], world: World) -> dict[str, float]:
    if world.size == 1 or not values:
        return values
    keys = sorted(values)
    tensor = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64,
                          device=world.device if world.device.type == "cuda" else "cpu")
    dist.all_reduce(tensor)
    return {k: float(v) / world.size for k, v in zip(keys, tensor.tolist())}


def barrier(world: World) -> None:
    if world.size > 1:
        dist.barrier()


def exit_skipping_teardown(code: int = 0) -> NoReturn:
    """Flush the standard streams and leave the process by `os._exit(code)`, without the
    interpreter's teardown. For the end of a torchrun process, once its files are written and its
    process group destroyed: two gloo processes running the Trainer aborted in that teardown in 5
    of 64 runs on the 2-core VM, always after all their work ("terminate called without an active
    exception" in a C++ destructor, no Python frame; none of the next 230; docs/results.md,
    2026-12-24 10:07), which torchrun reports as a failed run."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
