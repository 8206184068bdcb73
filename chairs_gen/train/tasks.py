"""What the training loop trains: one task per model kind.

A task holds the model (whose `forward(batch, draws)` returns `(loss, metrics)`), the train and
val datasets, the collate function, `draws(n, generator)` (the random choices of a step, drawn
per global batch by the loop) and `describe()` (the JSON saved in checkpoints).
"""

from __future__ import annotations

from pathlib import Path

import torch

from chairs_gen.data.prepared import PreparedDataset, collate_samples, read_manifest
from chairs_gen.errors import ChairsGenError
from chairs_gen.train.config import Recipe


def _data_description(directory: Path, manifest: dict) -> dict:
    return {"dir": str(directory), "recipe": manifest["recipe"], "seed": manifest["seed"], "body": manifest["body"],
            "counts": manifest["counts"], "provenance": manifest.get("provenance", {})}


class DiffusionTask:
    kind = "diffusion"

    def __init__(self, recipe: Recipe, data_dir: str | Path | None = None):
        from chairs_gen.models.pose_diffusion import build_pose_diffusion

        directory = Path(data_dir or recipe.data.dir)
        self.manifest = read_manifest(directory)
        self.directory = directory
        self.initialised_from: str | None = None  # the checkpoint `initialise_from` read
        data = recipe.data
        self.train_set = PreparedDataset(directory, data.train_split, num_points=data.num_points)
        if len(self.train_set) == 0:
            raise ChairsGenError(f"{directory}: the {data.train_split!r} split is empty")
        interactions = sorted({p for e in self.manifest["objects"] if e["split"] == data.train_split
                               for p in e["programs"]} or {"unlabeled"})
        self.model = build_pose_diffusion(recipe.model, self.train_set.body_params(), interactions)
        if self.model.config.joint_loss_weight > 0:  # the joints are posed by the data's own body
            from chairs_gen.body.load import load_body_model, spec_of_model_name

            self.model.attach_joint_loss(load_body_model(spec_of_model_name(self.manifest["body"])))
        self.train_set.tokenizer = self.model.tokenizer
        val_counts = self.manifest["counts"].get(data.val_split, 0) if data.val_split else 0
        self.val_set = (PreparedDataset(directory, data.val_split, num_points=data.num_points,
                                        tokenizer=self.model.tokenizer) if val_counts else None)

    def collate(self, samples: list[dict]) -> dict:
        batch = collate_samples(samples)
        indices = {name: i for i, name in enumerate(self.model.interactions)}
        batch["interaction_index"] = torch.tensor([indices.get(name, 0) for name in batch["interaction"]])
        return batch

    def draws(self, batch_size: int, generator: torch.Generator) -> dict:
        return self.model.draws(batch_size, generator)

    def initialise_from(self, directory: str | Path) -> list[str]:
        """Start from the sampling weights and the tokenizer of the diffusion checkpoint at
        `directory` (fine-tuning; a shipped model has no optimiser state to resume). The recipe may
        add modules that start as the identity (`use_object_extent`); they are left as built and
        their parameter names returned. Anything else that differs is an error: a tensor of
        another shape, one the recipe's model lacks, another label vocabulary or token layout."""
        from chairs_gen.train.checkpoint import CheckpointError, check_fits, load_checkpoint

        source, _ = load_checkpoint(directory, "diffusion")
        if source.interactions != self.model.interactions:
            raise CheckpointError(f"{directory}: its interactions ({', '.join(source.interactions[1:])}) are not this "
                                  f"data's ({', '.join(self.model.interactions[1:])})")
        if source.tokenizer.config != self.model.tokenizer.config:
            raise CheckpointError(f"{directory}: its token layout {source.tokenizer.config} is not the recipe's "
                                  f"{self.model.tokenizer.config}")
        weights = source.state_dict()
        check_fits(self.model, weights, str(directory), allow_missing=True)
        self.model.load_state_dict(weights, strict=False)
        # the network learned on tokens normalised by the source's statistics: keep them (the
        # datasets hold this same tokenizer object)
        self.model.tokenizer.mean, self.model.tokenizer.std = source.tokenizer.mean.clone(), source.tokenizer.std.clone()
        self.initialised_from = str(directory)
        return sorted(set(self.model.state_dict()) - set(weights))

    def describe(self) -> dict:
        description = {**self.model.describe(), "data": _data_description(self.directory, self.manifest)}
        if self.initialised_from:
            description["initialised_from"] = self.initialised_from
        return description


def build_task(recipe: Recipe, data_dir: str | Path | None = None, progress: bool = False):
    """The recipe's task; `progress` shows bars for long data preparation (the prior's voxel pairs)."""
    if recipe.kind == "diffusion":
        return DiffusionTask(recipe, data_dir)
    from chairs_gen.train.prior_task import PriorTask

    return PriorTask(recipe, data_dir, progress)
