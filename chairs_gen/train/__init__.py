"""Training: one loop (`loop.Trainer`) for the diffusion model and the interaction prior, recipes
from TOML (`config`), checkpoints (`checkpoint`), data parallelism with torchrun (`distributed`)."""

from __future__ import annotations

from pathlib import Path

from chairs_gen.errors import ChairsGenError
from chairs_gen.train.config import KINDS, Recipe, load_recipe


def run_training(kind: str, config: str | Path, *, data: str | None = None, out: str | Path | None = None,
                 resume: bool = False, init: str | Path | None = None, progress: bool = True,
                 overrides: dict | None = None) -> dict:
    """Train `kind` with the recipe at `config`; returns the last logged metrics (on the main
    process; {} on the others, so a torchrun run reports them once). `init`: a
    diffusion checkpoint (a shipped model will do) whose weights and tokenizer the run starts
    from, with a new optimiser and schedule (`DiffusionTask.initialise_from`)."""
    import torch

    from chairs_gen.train.distributed import close_world, init_world
    from chairs_gen.train.loop import CHECKPOINT_DIR, Trainer
    from chairs_gen.train.tasks import build_task

    recipe = load_recipe(config, overrides)
    if recipe.kind != kind:
        raise ChairsGenError(f"{config}: a {recipe.kind} recipe, not {kind}")
    out = Path(out or Path("runs") / Path(config).stem)
    if resume and not (out / CHECKPOINT_DIR / "config.json").exists():
        raise ChairsGenError(f"{out}: no checkpoint to resume from")
    if init is not None and resume:
        raise ChairsGenError("--init starts a new run from a checkpoint's weights; --resume continues one: choose one")
    if init is not None and kind != "diffusion":
        raise ChairsGenError("--init is for diffusion runs")
    if not resume and (out / CHECKPOINT_DIR).exists():
        raise ChairsGenError(f"{out}: already holds a run; use --resume to continue it or another --out")
    world = init_world()
    try:
        if recipe.train.threads:
            torch.set_num_threads(recipe.train.threads)
        torch.manual_seed(recipe.train.seed)
        task = build_task(recipe, data, progress=progress and world.main)
        if init is not None:
            new = task.initialise_from(init)
            if world.main:
                added = f"; new (kept at their initialisation): {', '.join(new)}" if new else ""
                print(f"initialised from {init}{added}")
        trainer = Trainer(recipe, task, out, world, progress=progress)
        if resume:
            trainer.resume()
        metrics = trainer.run()
        return metrics if world.main else {}
    finally:
        close_world(world)


__all__ = ["KINDS", "Recipe", "load_recipe", "run_training"]
