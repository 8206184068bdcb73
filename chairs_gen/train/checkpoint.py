"""Checkpoints: safetensors weights + JSON, never pickle.

    DIR/config.json                  kind, recipe, the task's model description (config, tokenizer
                                     statistics, interaction labels, body model, data provenance), step
    DIR/model.safetensors            the weights to sample with (the EMA weights when there is an EMA)
    DIR/training_state.safetensors   raw weights, optimiser moments, RNG states (for --resume)
    DIR/training_state.json          step, epoch, position in the epoch, scheduler, optimiser groups

The folder is written to a temporary sibling and renamed, so a checkpoint is complete or absent.
Loading compares the file's tensors with the model built from its config and says exactly what
differs.
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from chairs_gen.errors import ChairsGenError
from chairs_gen.files import atomic_directory, read_versioned_json

FORMAT_VERSION = 1
CONFIG, WEIGHTS, STATE, STATE_JSON = "config.json", "model.safetensors", "training_state.safetensors", "training_state.json"


class CheckpointError(ChairsGenError):
    """A checkpoint folder that is missing, malformed or does not fit the model."""


def _contiguous(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().contiguous() for k, v in tensors.items()}


def optimizer_tensors(optimizer: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """The optimiser's state as flat tensors `optimizer.<param>.<name>` plus its JSON part."""
    state = optimizer.state_dict()
    tensors, scalars = {}, {}
    for index, values in state["state"].items():
        for name, value in values.items():
            if torch.is_tensor(value):
                tensors[f"optimizer.{index}.{name}"] = value
            else:
                scalars[f"{index}.{name}"] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars}


def load_optimizer(optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        if key.startswith("optimizer."):
            _, index, name = key.split(".", 2)
            state.setdefault(int(index), {})[name] = value
    for key, value in meta["scalars"].items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def save_checkpoint(directory: str | os.PathLike, *, config: dict, weights: dict[str, torch.Tensor],
                    training: dict | None = None) -> Path:
    """Write a checkpoint folder atomically. `training` (for resuming) holds `model` (raw state
    dict), `optimizer`, `scheduler` (state dict), `ema` (or None) and `position` (JSON)."""
    directory = Path(directory)
    with atomic_directory(directory) as tmp:
        save_file(_contiguous(weights), str(tmp / WEIGHTS))
        if training is not None:
            opt_tensors, opt_meta = optimizer_tensors(training["optimizer"])
            tensors = {f"model.{k}": v for k, v in training["model"].items()}
            tensors.update(opt_tensors)
            tensors["rng.torch"] = torch.get_rng_state()
            if torch.cuda.is_available():
                for i, s in enumerate(torch.cuda.get_rng_state_all()):
                    tensors[f"rng.cuda.{i}"] = s
            save_file(_contiguous(tensors), str(tmp / STATE))
            state_json = {"position": training["position"], "scheduler": training["scheduler"].state_dict(),
                          "optimizer": opt_meta, "python_rng": _python_rng_state()}
            (tmp / STATE_JSON).write_text(json.dumps(state_json, indent=1))
        (tmp / CONFIG).write_text(json.dumps({"format_version": FORMAT_VERSION, **config}, indent=2) + "\n")
    return directory


def _python_rng_state():
    version, internal, gauss = random.getstate()
    return [version, list(internal), gauss]


def read_config(directory: str | os.PathLike) -> dict:
    return read_versioned_json(Path(directory) / CONFIG, FORMAT_VERSION,
                               f"{directory}: not a checkpoint (no {CONFIG})", CheckpointError)


def read_weights(directory: str | os.PathLike) -> dict[str, torch.Tensor]:
    path = Path(directory) / WEIGHTS
    if not path.is_file():
        raise CheckpointError(f"{directory}: no {WEIGHTS}")
    try:
        return load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types for damaged files
        raise CheckpointError(f"{path}: unreadable ({exc})") from None


def check_fits(model: torch.nn.Module, weights: dict[str, torch.Tensor], where: str,
               allow_missing: bool = False) -> None:
    """Raise a CheckpointError that lists every missing, unexpected and mis-shaped tensor
    (`allow_missing`: tensors of the model that the weights lack are not an error)."""
    expected = model.state_dict()
    missing = [] if allow_missing else sorted(set(expected) - set(weights))
    unexpected = sorted(set(weights) - set(expected))
    shapes = [f"{k} {tuple(weights[k].shape)} in the file vs {tuple(v.shape)} in the model"
              for k, v in expected.items() if k in weights and weights[k].shape != v.shape]
    problems = []
    if missing:
        problems.append(f"missing {len(missing)} tensor(s) ({', '.join(missing[:3])}{'...' if len(missing) > 3 else ''})")
    if unexpected:
        problems.append(f"{len(unexpected)} unexpected tensor(s) ({', '.join(unexpected[:3])}"
                        f"{'...' if len(unexpected) > 3 else ''})")
    if shapes:
        problems.append("shape mismatch: " + "; ".join(shapes[:3]) + ("..." if len(shapes) > 3 else ""))
    if problems:
        raise CheckpointError(f"{where}: the weights do not fit the model: " + "; ".join(problems))


def load_weights_into(model: torch.nn.Module, directory: str | os.PathLike) -> None:
    weights = read_weights(directory)
    check_fits(model, weights, str(directory))
    model.load_state_dict(weights)


def load_training_state(directory: str | os.PathLike, model: torch.nn.Module, optimizer, scheduler) -> dict:
    """Restore raw weights, optimiser, scheduler and RNG states; returns the JSON part."""
    directory = Path(directory)
    if not (directory / STATE).is_file() or not (directory / STATE_JSON).is_file():
        raise CheckpointError(f"{directory}: no training state to resume from (a shipped model has none)")
    tensors = load_file(str(directory / STATE))
    meta = json.loads((directory / STATE_JSON).read_text())
    raw = {k.removeprefix("model."): v for k, v in tensors.items() if k.startswith("model.")}
    check_fits(model, raw, str(directory))
    model.load_state_dict(raw)
    load_optimizer(optimizer, tensors, meta["optimizer"])
    scheduler.load_state_dict(meta["scheduler"])
    torch.set_rng_state(tensors["rng.torch"])
    cuda_states = [tensors[k] for k in sorted(tensors) if k.startswith("rng.cuda.")]
    if cuda_states and torch.cuda.is_available() and len(cuda_states) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(cuda_states)
    version, internal, gauss = meta["python_rng"]
    random.setstate((version, tuple(internal), gauss))
    return meta


def describe_config_difference(old: dict, new: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two JSON-like dicts, as 'key: old -> new'."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key, "<absent>"), new.get(key, "<absent>")
        name = f"{prefix}{key}"
        if isinstance(a, dict) and isinstance(b, dict):
            out += describe_config_difference(a, b, name + ".")
        elif a != b:
            out.append(f"{name}: {a!r} -> {b!r}")
    return out


_KIND_NAMES = {"diffusion": "a diffusion model", "prior": "an interaction prior"}


def load_model(directory: str | os.PathLike):
    """(kind, model) from a checkpoint folder, in eval mode: a `PoseDiffusion`, an
    `InteractionPrior` or a `PriorEnsemble`, rebuilt from its config and checked against the weights."""
    config = read_config(directory)
    return config.get("kind"), model_from_config(config, directory)


def load_checkpoint(directory: str | os.PathLike, kind: str):
    """(model, config) of a checkpoint that must hold a model of `kind` ("diffusion" or "prior");
    any other kind is a CheckpointError. The config is read once, for both."""
    config = read_config(directory)
    if config.get("kind") != kind:
        raise CheckpointError(f"{directory}: a {config.get('kind')} checkpoint, not {_KIND_NAMES[kind]}")
    return model_from_config(config, directory), config


def model_from_config(config: dict, directory: str | os.PathLike):
    """The model a checkpoint's config describes, with the folder's weights loaded, in eval mode."""
    kind = config.get("kind")
    if kind == "diffusion":
        from chairs_gen.models.pose_diffusion import PoseDiffusion

        model = PoseDiffusion.from_description(config["model"])
        load_weights_into(model, directory)
    elif kind == "prior":
        from chairs_gen.models.prior import InteractionPrior, PriorConfig, PriorEnsemble

        members = config["model"].get("members")
        if members is None:  # one trained prior; its training wrapper's names start with "prior."
            model = InteractionPrior(PriorConfig.from_dict(config["model"]["config"]))
            weights = {k.removeprefix("prior."): v for k, v in read_weights(directory).items()}
        else:  # an ensemble (`save_prior_ensemble`): "members.<i>." names
            model = PriorEnsemble([InteractionPrior(PriorConfig.from_dict(m["model"]["config"])) for m in members])
            weights = read_weights(directory)
        check_fits(model, weights, str(directory))
        model.load_state_dict(weights)
    else:
        raise CheckpointError(f"{directory}: unknown model kind {kind!r}")
    return model.eval()


def save_prior_ensemble(members: list[str | os.PathLike], out: str | os.PathLike) -> Path:
    """Combine trained interaction-prior checkpoints into one prior checkpoint that scores with
    their mean (`PriorEnsemble`). Its config keeps every member's own config (recipe, step, data
    provenance) and where it came from; the members must share their body and voxel resolutions.
    The weights are stored in float16 and loaded back into float32: half the size (three default
    members: 9.6 MB), while the scores move by under 1e-3 and the AUROC not at all in its fourth
    decimal (docs/results.md)."""
    from chairs_gen.models.prior import PriorEnsemble

    configs, models = [], []
    for member in members:
        model, config = load_checkpoint(member, "prior")
        if isinstance(model, PriorEnsemble):
            raise CheckpointError(f"{member}: already an ensemble; give its members instead")
        configs.append(config)
        models.append(model)
    bodies = sorted({str(config["model"].get("body")) for config in configs})
    if len(bodies) > 1:
        raise CheckpointError(f"the members were trained with different bodies ({', '.join(bodies)})")
    try:
        ensemble = PriorEnsemble(models)
    except ValueError as exc:
        raise CheckpointError(str(exc)) from None
    described = [{"source": str(member), **{k: v for k, v in config.items() if k != "format_version"}}
                 for member, config in zip(members, configs)]
    config = {"kind": "prior", "model": {"body": configs[0]["model"].get("body"), "members": described}}
    weights = {k: v.half() if v.is_floating_point() else v for k, v in ensemble.state_dict().items()}
    return save_checkpoint(out, config=config, weights=weights)
