"""Model speed on this machine: training samples/s of the default recipes, sampling 32 poses for
one object (DDIM-20, DDPM-100, with physics guidance), prior scoring of 32 candidates.

    python benchmarks/models.py [--repeats 3] [--threads 2]

Targets (2-core CPU): DDIM-20 < 1 s, DDPM-100 < 5 s, guided < 3x unguided, prior scoring < 0.3 s.
Models are freshly initialised (speed does not depend on the weights), except the shipped prior
(a three-member ensemble), timed as it scores in the filter.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from timing import timed  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def row(name: str, ms: float, target: str = "") -> None:
    print(f"| {name:<52} | {ms:>10.1f} | {target:<10} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from tiny_data import write_tiny_dataset

    from chairs_gen.body import load_body_model
    from chairs_gen.models.diffusion import DDIMSampler, DDPMSampler, PhysicsGuidance
    from chairs_gen.models.guidance import InteractionObjective
    from chairs_gen.models.prior import InteractionPrior, PriorConfig
    from chairs_gen.sampling import SampleSettings, default_model_dir, sampler_and_guidance
    from chairs_gen.train.checkpoint import load_model
    from chairs_gen.train.config import load_recipe
    from chairs_gen.train.distributed import World
    from chairs_gen.train.loop import Trainer
    from chairs_gen.train.tasks import DiffusionTask

    print(f"torch threads: {torch.get_num_threads()}")
    print(f"| {'measurement':<52} | {'ms':>10} | {'target':<10} |")
    print(f"|{'-' * 54}|{'-' * 12}|{'-' * 12}|")
    body = load_body_model()
    with tempfile.TemporaryDirectory() as tmp:
        data = write_tiny_dataset(Path(tmp) / "data", per_object=64)
        for recipe_name in ("diffusion.toml", "diffusion_scenediffuser.toml"):
            recipe = load_recipe(ROOT / "training" / recipe_name)
            recipe.train.threads = args.threads
            task = DiffusionTask(recipe, data)
            trainer = Trainer(recipe, task, Path(tmp) / recipe_name, World(), progress=False)
            batch, draws = trainer.global_batch_at(0)
            ms = timed(lambda: trainer.train_step(batch, draws), args.repeats, warmup=1)
            row(f"train step, {recipe_name}, batch {recipe.train.batch_size}", ms,
                f"{recipe.train.batch_size / ms * 1e3:.0f} samples/s")

            model = task.model.eval()
            samples = [task.train_set[i] for i in range(32)]
            obj = task.train_set.object(samples[0]["object_id"])
            state = samples[0]["joint_values"][: obj.num_joints]
            one = task.collate([samples[0]] * 32)
            generator = lambda: torch.Generator().manual_seed(0)  # noqa: E731
            ddim = timed(lambda: model.sample(one, DDIMSampler(model.schedule, steps=20), generator=generator()),
                         args.repeats, warmup=1)
            row(f"sample 32, DDIM-20, {model.config.network}", ddim, "< 1000")
            ddpm = timed(lambda: model.sample(one, DDPMSampler(model.schedule), generator=generator()),
                         args.repeats, warmup=1)
            row(f"sample 32, DDPM-100, {model.config.network}", ddpm, "< 5000")
            cfg = timed(lambda: model.sample(one, DDIMSampler(model.schedule, steps=20), cfg_scale=2.0,
                                             generator=generator()), args.repeats, warmup=1)
            row("sample 32, DDIM-20 + classifier-free guidance", cfg, "")
            objective = InteractionObjective(body, model.tokenizer, obj, state[None])
            guided = timed(lambda: model.sample(one, DDIMSampler(model.schedule, steps=20), generator=generator(),
                                                guidance=PhysicsGuidance(objective, scale=1e3)),
                           args.repeats, warmup=1)
            row(f"sample 32, DDIM-20 + physics guidance ({guided / ddim:.1f}x)", guided, "< 3x")
            # what `chairs-gen sample` draws with by default (the recipe's [model.sampling], unguided),
            # with --guidance, and with --guidance --steps at half the recipe's
            settings = SampleSettings().for_model(model)
            for whose, steps, guided in (("the recipe's", settings.steps, False), ("the recipe's", settings.steps, True),
                                         ("half the recipe's", settings.steps // 2, True)):
                sampler, guidance = sampler_and_guidance(model, body, obj, state,
                                                         replace(settings, steps=steps, guidance=guided))
                own = timed(lambda: model.sample(one, sampler, guidance=guidance, generator=generator()),
                            args.repeats, warmup=1)
                where = f" + guidance where abar >= {settings.guidance_min_alpha_cumprod:g}" if guided else ""
                row(f"sample 32, {whose} DDIM-{steps}{where}", own, "< 5000")
    shipped = load_model(default_model_dir("prior"))[1]  # the shipped prior: an ensemble of three defaults
    for name, prior in (("default", InteractionPrior(PriorConfig()).eval()), ("shipped ensemble", shipped),
                        ("paper size", InteractionPrior(PriorConfig.paper()).eval())):
        top = prior.resolutions[0]
        objects = (torch.rand(32, 1, top, top, top) < 0.05).float()
        humans = [(torch.rand(32, 1, r, r, r) < 0.05).float() for r in prior.resolutions]
        with torch.no_grad():
            ms = timed(lambda: prior.score(objects, humans), args.repeats, warmup=1)
        row(f"prior score 32 candidates, {name} ({top}^3)", ms, "< 300")


if __name__ == "__main__":
    main()
