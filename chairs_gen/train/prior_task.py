"""The interaction prior's training task: voxel pairs (human, object, perturbed object) from a
prepared dataset, precomputed once into the cache, and the CHAIRS paper's four-term loss."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch
from torch import nn

from chairs_gen.data.prepared import PreparedDataset, read_manifest
from chairs_gen.errors import ChairsGenError
from chairs_gen.files import cache_dir
from chairs_gen.train.config import Recipe
from chairs_gen.train.tasks import _data_description


class PriorModel(nn.Module):
    """`InteractionPrior` with the training interface: forward(batch, draws) -> (loss, metrics).
    In training mode the draws augment the batch (mirrored pairs, fresh negatives); evaluation
    (validation) sees the cached pairs as they are."""

    def __init__(self, config):
        from chairs_gen.models.prior import InteractionPrior

        super().__init__()
        self.config = config
        self.prior = InteractionPrior(config)

    def forward(self, batch: dict, draws: dict):
        from chairs_gen.data.voxel_pairs import augment_pairs
        from chairs_gen.models.prior import prior_loss

        objects, perturbed, human = batch["object"], batch["perturbed"], list(batch["human"])
        if self.training and draws:
            objects, perturbed, human = augment_pairs(objects, perturbed, human, draws)
        loss, metrics = prior_loss(self.prior, objects, human, perturbed, self.config)
        return loss, {k: v for k, v in metrics.items() if k != "loss"}


def voxel_pairs(directory: Path, split: str, body, resolutions, seed: int, progress: bool = False):
    """The split's voxel pairs, precomputed into (or read from) the cache folder."""
    from chairs_gen.data.voxel_pairs import VoxelPairs

    dataset = PreparedDataset(directory, split, num_points=256)
    pairs = VoxelPairs(dataset, body, resolutions, seed=seed)
    if len(dataset) == 0:
        return pairs
    key = json.dumps({"dir": str(directory.resolve()), "split": split, "manifest": read_manifest(directory)["counts"],
                      **pairs.cache_key()}, sort_keys=True, default=str)
    path = cache_dir("voxel_pairs") / f"{hashlib.sha256(key.encode()).hexdigest()[:20]}.npz"
    return pairs.precompute(path, progress=progress)


class PriorTask:
    kind = "prior"

    def __init__(self, recipe: Recipe, data_dir: str | Path | None = None, progress: bool = False):
        from chairs_gen.body.load import load_body_model
        from chairs_gen.models.prior import PriorConfig

        self.directory = Path(data_dir or recipe.data.dir)
        self.manifest = read_manifest(self.directory)
        try:
            config = PriorConfig.from_dict(recipe.model)
        except (TypeError, ValueError) as exc:
            raise ChairsGenError(f"[model]: {exc}") from None
        self.body_spec = recipe.data.body
        body = load_body_model(self.body_spec)
        self.model = PriorModel(config)
        self.train_set = voxel_pairs(self.directory, recipe.data.train_split, body, config.resolutions, recipe.train.seed,
                                     progress)
        if len(self.train_set) == 0:
            raise ChairsGenError(f"{self.directory}: the {recipe.data.train_split!r} split is empty")
        val = recipe.data.val_split
        self.val_set = (voxel_pairs(self.directory, val, body, config.resolutions, recipe.train.seed + 1, progress)
                        if val and self.manifest["counts"].get(val, 0) else None)

    def collate(self, samples: list[dict]) -> dict:
        return {"object": torch.stack([s["object"] for s in samples]),
                "perturbed": torch.stack([s["perturbed"] for s in samples]),
                "human": [torch.stack([s["human"][i] for s in samples]) for i in range(len(samples[0]["human"]))],
                "object_id": [s["object_id"] for s in samples]}

    def draws(self, batch_size: int, generator: torch.Generator) -> dict:
        from chairs_gen.data.voxel_pairs import augmentation_draws

        config = self.model.config
        return augmentation_draws(batch_size, generator, config.mirror, config.fresh_negatives)

    def describe(self) -> dict:
        return {"config": self.model.config.to_dict(), "body": self.body_spec,
                "data": _data_description(self.directory, self.manifest)}
