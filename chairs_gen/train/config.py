"""Training configuration: dataclasses read from TOML recipes (`training/*.toml`).

A recipe has a top-level `kind` ("diffusion" or "prior") and three tables: `[train]` (this
module's `TrainConfig`), `[data]` (`DataConfig`) and `[model]` (read by the task of that kind
into its own dataclasses). Unknown keys are an error that lists the valid ones, so a typo never
silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from chairs_gen.configs import config_from_dict
from chairs_gen.errors import ChairsGenError

KINDS = ("diffusion", "prior")


@dataclass
class TrainConfig:
    seed: int = 0
    batch_size: int = 32  # per process; the global batch is batch_size x world size
    steps: int = 0  # 0: epochs x steps per epoch
    stop_at: int = 0  # stop (with a checkpoint) at this step as if interrupted; --resume continues
    epochs: int = 10
    lr: float = 3e-4
    weight_decay: float = 0.01
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 100
    min_lr_ratio: float = 0.05  # the cosine decays to lr x this
    grad_clip: float = 1.0
    ema_decay: float = 0.0  # 0: no EMA (the prior); the diffusion recipes use 0.999
    log_every: int = 10
    checkpoint_every: int = 500
    validate: bool = True  # validation loss after every epoch (when the data has a val split)
    val_batches: int = 20  # at most this many batches of the val split
    amp: bool = True  # bf16 autocast on CUDA (never on CPU)
    workers: int = 0  # DataLoader worker processes
    threads: int = 0  # torch CPU threads per process (0: torch's default)


@dataclass
class DataConfig:
    dir: str = "datasets/chairs-like"
    train_split: str = "train"
    val_split: str = "val"
    num_points: int = 2048
    body: str = "open"


@dataclass
class Recipe:
    kind: str
    train: TrainConfig = field(default_factory=TrainConfig)
    data: DataConfig = field(default_factory=DataConfig)
    model: dict = field(default_factory=dict)
    source: str | None = None

    def to_dict(self) -> dict:
        return {"kind": self.kind, "train": dataclasses.asdict(self.train), "data": dataclasses.asdict(self.data),
                "model": self.model}


def load_recipe(path: str | os.PathLike, overrides: dict[str, Any] | None = None) -> Recipe:
    """Read a TOML recipe; `overrides` maps "table.key" to a value (from the command line)."""
    path = Path(path)
    if not path.is_file():
        raise ChairsGenError(f"{path}: no such training recipe")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ChairsGenError(f"{path}: malformed TOML ({exc})") from None
    for dotted, value in (overrides or {}).items():
        *tables, key = dotted.split(".")
        target = raw
        for table in tables:  # "model.encoder.norm" reaches into [model.encoder]
            target = target.setdefault(table, {})
            if not isinstance(target, dict):
                raise ChairsGenError(f"--set {dotted}: {table} is a value, not a table")
        target[key] = value
    return recipe_from_dict(raw, str(path))


def recipe_from_dict(raw: dict, where: str = "recipe") -> Recipe:
    raw = dict(raw)
    kind = raw.pop("kind", None)
    if kind not in KINDS:
        raise ChairsGenError(f"{where}: kind must be one of {', '.join(KINDS)}, got {kind!r}")
    unknown = sorted(set(raw) - {"train", "data", "model"})
    if unknown:
        raise ChairsGenError(f"{where}: unknown table(s) {', '.join(unknown)}; valid: train, data, model")
    return Recipe(kind, config_from_dict(TrainConfig, raw.get("train"), f"{where} [train]"),
                  config_from_dict(DataConfig, raw.get("data"), f"{where} [data]"), dict(raw.get("model", {})), where)
