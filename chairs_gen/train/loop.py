"""The one training loop, shared by the diffusion model and the interaction prior.

A task (see `tasks.py`) supplies the model, whose `forward(batch, draws)` returns `(loss,
metrics)`, the datasets, a collate function, the per-sample random draws for a global batch and a
JSON description for checkpoints. The loop does the rest: AdamW with linear warmup and cosine
decay, gradient clipping, an optional EMA of the weights, bf16 autocast on CUDA, validation after
every epoch, a metrics JSONL, a progress bar, checkpoints every N steps and at the end, `--resume`
and DDP.

Randomness that defines a step (diffusion steps, noise, condition dropout) is drawn for the whole
global batch from a generator seeded by (seed, step) and sliced per rank, and the data order is
seeded by (seed, epoch): so a resumed run repeats the uninterrupted run's losses, and N processes
compute the gradient of the same global batch as one process would.
"""

from __future__ import annotations

import copy
import json
import math
import time
from pathlib import Path

import torch
from torch.nn.parallel import DistributedDataParallel

from chairs_gen.errors import ChairsGenError
from chairs_gen.files import atomic_path
from chairs_gen.train.checkpoint import (describe_config_difference, load_training_state, read_config,
                                         save_checkpoint)
from chairs_gen.train.config import Recipe
from chairs_gen.train.distributed import World, barrier, epoch_batches, mean_over_ranks, rank_slice

CHECKPOINT_DIR = "checkpoint"
METRICS = "metrics.jsonl"


class EMA:
    """Exponential moving average of parameters (buffers copied), with DDPM-style warm-up of the
    decay so early averages are not dominated by the initialisation."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay = decay
        self.shadow = {k: v.detach().clone() for k, v in model.state_dict().items()}

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int) -> None:
        decay = min(self.decay, (1 + step) / (10 + step))
        for name, value in model.state_dict().items():
            if value.dtype.is_floating_point:
                self.shadow[name].lerp_(value.detach(), 1 - decay)
            else:
                self.shadow[name].copy_(value)


def warmup_cosine(warmup: int, total: int, min_ratio: float):
    def factor(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        progress = min(1.0, (step - warmup) / max(1, total - warmup))
        return min_ratio + (1 - min_ratio) * 0.5 * (1 + math.cos(math.pi * progress))
    return factor


def _append_jsonl(path: Path, record: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


def _learned(description: dict) -> dict:
    """A model description without its `sampling` tables (how a model is sampled is not learned, so
    a run may resume with new sampling defaults; the checkpoints it writes then carry the new ones)
    and without where its weights started (`initialised_from`: a resumed run keeps the saved one)."""
    return {k: _learned(v) if isinstance(v, dict) else v for k, v in description.items()
            if k not in ("sampling", "initialised_from")}


def _truncate_metrics(path: Path, step: int) -> None:
    """On resume, drop records logged after the checkpoint (they will be logged again)."""
    if not path.exists():
        return
    kept = [line for line in path.read_text().splitlines() if line and json.loads(line).get("step", 0) <= step]
    with atomic_path(path) as tmp:
        tmp.write_text("".join(line + "\n" for line in kept))


def _to_device(batch, device: torch.device):
    if torch.is_tensor(batch):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, dict):
        return {k: _to_device(v, device) for k, v in batch.items()}
    if isinstance(batch, (list, tuple)) and batch and torch.is_tensor(batch[0]):
        return type(batch)(_to_device(v, device) for v in batch)
    return batch


class Trainer:
    def __init__(self, recipe: Recipe, task, out: str | Path, world: World, *, progress: bool = True):
        self.recipe, self.task, self.world = recipe, task, world
        self.config = recipe.train
        self.out = Path(out)
        self.progress = progress and world.main
        self.model = task.model.to(world.device)
        # Which parameters a step uses depends on its data (no dropped condition: the null tokens
        # go unused), so DDP must look for unused ones or it would silently skip reducing buckets.
        self.wrapped = (DistributedDataParallel(self.model, device_ids=[world.device.index] if world.device.type == "cuda"
                                                else None, find_unused_parameters=True)
                        if world.size > 1 else self.model)
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=self.config.lr, betas=self.config.betas,
                                           weight_decay=self.config.weight_decay)
        self.global_batch = self.config.batch_size * world.size
        self.steps_per_epoch = len(task.train_set) // self.global_batch
        if self.steps_per_epoch == 0:
            raise ChairsGenError(f"the training split has {len(task.train_set)} samples, fewer than one global batch "
                                 f"({self.global_batch}); lower [train] batch_size")
        self.total_steps = self.config.steps or self.config.epochs * self.steps_per_epoch
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer, warmup_cosine(self.config.warmup_steps, self.total_steps, self.config.min_lr_ratio))
        self.ema = EMA(self.model, self.config.ema_decay) if self.config.ema_decay > 0 else None
        self.step, self.epoch, self.batch_in_epoch = 0, 0, 0
        self.autocast = world.device.type == "cuda" and self.config.amp

    # ------------------------------------------------------------------ checkpoints
    def describe(self) -> dict:
        return {"kind": self.recipe.kind, "recipe": self.recipe.to_dict(), "model": self.task.describe(),
                "step": self.step, "epoch": self.epoch}

    def sampling_weights(self) -> dict[str, torch.Tensor]:
        return self.ema.shadow if self.ema else self.model.state_dict()

    def save(self) -> None:
        if not self.world.main:
            return
        training = {"model": self.model.state_dict(), "optimizer": self.optimizer, "scheduler": self.scheduler,
                    "position": {"step": self.step, "epoch": self.epoch, "batch_in_epoch": self.batch_in_epoch}}
        weights = self.sampling_weights()
        if self.ema:
            training["model"].update({f"_ema.{k}": v for k, v in self.ema.shadow.items()})
        save_checkpoint(self.out / CHECKPOINT_DIR, config=self.describe(), weights=weights, training=training)

    def resume(self) -> None:
        directory = self.out / CHECKPOINT_DIR
        saved = read_config(directory)
        differences = describe_config_difference(_learned(saved["model"]), _learned(self.task.describe()))
        differences += describe_config_difference(_learned(saved["recipe"]["model"]), _learned(self.recipe.model),
                                                  "model.")
        if differences:
            raise ChairsGenError(f"{directory}: cannot resume, the model differs: " + "; ".join(differences[:4]))
        # the raw weights and the EMA shadow travel together in the training state
        if "initialised_from" in saved["model"]:
            self.task.initialised_from = saved["model"]["initialised_from"]
        holder = _StateHolder(self.model, self.ema)
        meta = load_training_state(directory, holder, self.optimizer, self.scheduler)
        position = meta["position"]
        self.step, self.epoch, self.batch_in_epoch = position["step"], position["epoch"], position["batch_in_epoch"]
        if self.world.main:
            _truncate_metrics(self.out / METRICS, self.step)

    # ------------------------------------------------------------------ the loop
    def _draws(self, step: int) -> dict:
        generator = torch.Generator().manual_seed(self.config.seed * 1_000_003 + step)
        draws = self.task.draws(self.global_batch, generator)
        part = rank_slice(self.world, self.config.batch_size)
        return {k: v[part].to(self.world.device) for k, v in draws.items()}

    def _loader(self, epoch: int, start: int):
        batches = epoch_batches(len(self.task.train_set), self.global_batch, self.config.seed, epoch)[start:]
        part = rank_slice(self.world, self.config.batch_size)
        return torch.utils.data.DataLoader(self.task.train_set, batch_sampler=[b[part].tolist() for b in batches],
                                           collate_fn=self.task.collate, num_workers=self.config.workers)

    def backward(self, batch, draws) -> tuple[torch.Tensor, dict]:
        """Loss and metrics of one (per-rank) batch, gradients accumulated (averaged over ranks)."""
        self.model.train()
        with torch.autocast("cuda", dtype=torch.bfloat16, enabled=self.autocast):
            loss, metrics = self.wrapped(batch, draws)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        return loss, metrics

    def global_batch_at(self, step: int):
        """This rank's batch and draws of `step` (for checks: the same global batch on any world)."""
        epoch, index = divmod(step, self.steps_per_epoch)
        batch = next(iter(self._loader(epoch, index)))
        return _to_device(batch, self.world.device), self._draws(step)

    def train_step(self, batch, draws) -> dict[str, float]:
        loss, metrics = self.backward(batch, draws)
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.config.grad_clip)
        self.optimizer.step()
        self.scheduler.step()
        if self.ema:
            self.ema.update(self.model, self.step)
        return {"loss": float(loss.detach()), "grad_norm": float(grad_norm),
                **{k: float(v) for k, v in metrics.items()}}

    @torch.no_grad()
    def validate(self) -> dict[str, float] | None:
        val = self.task.val_set
        if not self.config.validate or val is None or len(val) == 0:
            return None
        model = self.model
        if self.ema:  # evaluate the weights that will be sampled with
            model = copy.deepcopy(self.model)
            model.load_state_dict(self.ema.shadow)
        model.eval()
        totals, count = {}, 0
        size = self.config.batch_size
        for start in range(0, min(len(val), size * self.config.val_batches), size):
            indices = list(range(start, min(start + size, len(val))))
            batch = _to_device(self.task.collate([val[i] for i in indices]), self.world.device)
            generator = torch.Generator().manual_seed(self.config.seed + 7919 * start)
            draws = {k: v.to(self.world.device) for k, v in self.task.draws(len(indices), generator).items()}
            loss, metrics = model(batch, draws)
            for k, v in {"loss": loss, **metrics}.items():
                totals[k] = totals.get(k, 0.0) + float(v) * len(indices)
            count += len(indices)
        return {f"val_{k}": v / count for k, v in totals.items()}

    def run(self) -> dict:
        from tqdm import tqdm

        if self.world.main:
            self.out.mkdir(parents=True, exist_ok=True)
        barrier(self.world)
        metrics_path = self.out / METRICS
        bar = tqdm(total=self.total_steps, initial=self.step, desc=f"train {self.recipe.kind}", unit="step",
                   disable=not self.progress)
        last: dict = {}
        started = time.perf_counter()
        while self.step < self.total_steps and not self._stopped():
            for batch in self._loader(self.epoch, self.batch_in_epoch):
                batch = _to_device(batch, self.world.device)
                record = self.train_step(batch, self._draws(self.step))
                self.step += 1
                self.batch_in_epoch += 1
                bar.update()
                if self.step % self.config.log_every == 0 or self.step == self.total_steps:
                    record = mean_over_ranks(record, self.world)
                    seconds = max(time.perf_counter() - started, 1e-9)
                    last = {"step": self.step, "epoch": self.epoch, "lr": self.scheduler.get_last_lr()[0], **record,
                            "samples_per_s": self.global_batch * self.config.log_every / seconds}
                    started = time.perf_counter()
                    bar.set_postfix(loss=f"{record['loss']:.4f}")
                    if self.world.main:
                        _append_jsonl(metrics_path, last)
                if self.step % self.config.checkpoint_every == 0:
                    self.save()
                if self.step >= self.total_steps or self._stopped():
                    break
            else:  # the epoch ran to its end
                self._end_epoch(metrics_path, last)
        bar.close()
        self.save()
        barrier(self.world)
        return last

    def _stopped(self) -> bool:
        return bool(self.config.stop_at) and self.step >= self.config.stop_at

    def _end_epoch(self, metrics_path: Path, last: dict) -> None:
        if self.world.main:
            val = self.validate()
            if val:
                _append_jsonl(metrics_path, {"step": self.step, "epoch": self.epoch, **val})
                last.update(val)
        barrier(self.world)
        self.epoch += 1
        self.batch_in_epoch = 0


class _StateHolder(torch.nn.Module):
    """The raw model plus `_ema.*` shadow tensors, so both restore from one state dict."""

    def __init__(self, model: torch.nn.Module, ema: EMA | None):
        super().__init__()
        self.inner, self.ema = model, ema

    def state_dict(self, *args, **kwargs):
        state = dict(self.inner.state_dict())
        if self.ema:
            state.update({f"_ema.{k}": v for k, v in self.ema.shadow.items()})
        return state

    def load_state_dict(self, state, strict: bool = True):
        raw = {k: v for k, v in state.items() if not k.startswith("_ema.")}
        self.inner.load_state_dict(raw, strict=strict)
        if self.ema:
            for k in self.ema.shadow:
                self.ema.shadow[k].copy_(state[f"_ema.{k}"])
