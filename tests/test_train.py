"""The training loop: a smoke run learns, checkpoints round-trip, resume repeats the loss curve,
two DDP processes compute the gradient of the same global batch as one process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from conftest import run_cli
from tiny_data import write_tiny_dataset

from chairs_gen.errors import ChairsGenError
from chairs_gen.models.pose_diffusion import PoseDiffusion
from chairs_gen.train import run_training
from chairs_gen.train.checkpoint import CheckpointError, check_fits, load_checkpoint, load_weights_into, read_config

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "training" / "smoke.toml"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return write_tiny_dataset(tmp_path_factory.mktemp("tiny") / "data")


def losses(run: Path) -> dict[int, float]:
    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    return {r["step"]: r["loss"] for r in records if "loss" in r}


@pytest.fixture(scope="module")
def smoke_run(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "smoke"
    run_training("diffusion", SMOKE, data=str(tiny), out=out, progress=False,
                 overrides={"train.steps": 60, "train.validate": False})
    return out


def test_smoke_run_learns_and_writes_a_checkpoint(smoke_run):
    curve = losses(smoke_run)
    first, last = curve[min(curve)], curve[max(curve)]
    assert max(curve) == 60 and last < 0.8 * first  # it learns (noise-prediction loss starts near 1)
    config = read_config(smoke_run / "checkpoint")
    assert config["kind"] == "diffusion" and config["step"] == 60
    assert config["model"]["interactions"] == ["none", "lean_back", "sit_upright"]
    assert config["model"]["data"]["recipe"] == "tiny"


def test_checkpoint_round_trip_and_mismatch_message(smoke_run, tiny):
    config = read_config(smoke_run / "checkpoint")
    model = PoseDiffusion.from_description(config["model"])
    load_weights_into(model, smoke_run / "checkpoint")
    again = PoseDiffusion.from_description(config["model"])
    load_weights_into(again, smoke_run / "checkpoint")
    for (name, a), b in zip(model.state_dict().items(), again.state_dict().values()):
        assert torch.equal(a, b), name
    # a model of another width does not fit: the message names what differs
    wider = dict(config["model"])
    wider["config"] = {**wider["config"], "denoiser": {**wider["config"]["denoiser"], "width": 96}}
    other = PoseDiffusion.from_description(wider)
    with pytest.raises(CheckpointError, match=r"shape mismatch: .* in the file vs .* in the model"):
        load_weights_into(other, smoke_run / "checkpoint")
    with pytest.raises(CheckpointError, match="missing 1 tensor"):
        weights = dict(model.state_dict())
        weights.pop(next(iter(weights)))
        check_fits(model, weights, "test")


def test_resume_repeats_the_uninterrupted_loss_curve(tiny, tmp_path):
    settings = {"train.steps": 30, "train.checkpoint_every": 10, "train.validate": True}
    run_training("diffusion", SMOKE, data=str(tiny), out=tmp_path / "whole", progress=False, overrides=settings)
    run_training("diffusion", SMOKE, data=str(tiny), out=tmp_path / "parts", progress=False,
                 overrides={**settings, "train.stop_at": 13})
    assert max(losses(tmp_path / "parts")) == 10  # logged every 5 steps: 5, 10 before the stop at 13
    # new sampling defaults are not a new model: the run resumes, and its checkpoint carries them
    run_training("diffusion", SMOKE, data=str(tiny), out=tmp_path / "parts", progress=False, resume=True,
                 overrides={**settings, "model.sampling.temperature": 0.5})
    assert read_config(tmp_path / "parts" / "checkpoint")["model"]["config"]["sampling"]["temperature"] == 0.5
    whole, parts = losses(tmp_path / "whole"), losses(tmp_path / "parts")
    assert sorted(whole) == sorted(parts)
    for step in whole:
        assert parts[step] == pytest.approx(whole[step], rel=1e-5, abs=1e-6), step
    a = load_file(str(tmp_path / "whole" / "checkpoint" / "model.safetensors"))
    b = load_file(str(tmp_path / "parts" / "checkpoint" / "model.safetensors"))
    assert all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)


def test_resume_and_restart_errors(smoke_run, tiny, tmp_path):
    with pytest.raises(ChairsGenError, match="already holds a run"):
        run_training("diffusion", SMOKE, data=str(tiny), out=smoke_run, progress=False)
    with pytest.raises(ChairsGenError, match="no checkpoint to resume"):
        run_training("diffusion", SMOKE, data=str(tiny), out=tmp_path / "none", resume=True, progress=False)
    with pytest.raises(ChairsGenError, match="cannot resume, the model differs: .*width"):
        run_training("diffusion", SMOKE, data=str(tiny), out=smoke_run, resume=True, progress=False,
                     overrides={"model.denoiser": {"width": 32, "depth": 2, "heads": 4}})


def test_init_starts_from_a_checkpoint_with_new_identity_modules(smoke_run, tiny, tmp_path):
    from chairs_gen.train.config import load_recipe
    from chairs_gen.train.tasks import DiffusionTask

    source_dir = smoke_run / "checkpoint"
    source = PoseDiffusion.from_description(read_config(source_dir)["model"])
    load_weights_into(source, source_dir)
    source.eval()
    settings = {"model.denoiser.use_object_extent": True, "train.validate": False, "train.ema_decay": 0.0}
    # the starting point: the source's weights and tokenizer, the new module as built (zero), the same outputs
    task = DiffusionTask(load_recipe(SMOKE, settings), tiny)
    new = task.initialise_from(source_dir)
    assert new and all(".extent_mlp." in k for k in new)
    weights = task.model.state_dict()
    assert all(torch.equal(v, weights[k]) for k, v in source.state_dict().items())
    assert task.model.tokenizer.state() == source.tokenizer.state()
    assert task.train_set.tokenizer is task.model.tokenizer
    g = torch.Generator().manual_seed(0)
    x_t = torch.randn(3, source.tokenizer.num_tokens, source.tokenizer.token_dim, generator=g)
    t = torch.tensor([3, 50, 90])
    batch = task.collate([task.train_set[i] for i in range(3)])
    started = task.model.eval()
    with torch.no_grad():
        torch.testing.assert_close(started.denoiser(x_t, t, started.condition(batch)),
                                   source.denoiser(x_t, t, source.condition(batch)))

    # training moves the new module; a stopped run resumes and keeps its provenance
    out = tmp_path / "extent"
    run_training("diffusion", SMOKE, data=str(tiny), out=out, init=source_dir, progress=False,
                 overrides={**settings, "train.steps": 20, "train.stop_at": 10})
    run_training("diffusion", SMOKE, data=str(tiny), out=out, resume=True, progress=False,
                 overrides={**settings, "train.steps": 20})
    config = read_config(out / "checkpoint")
    assert config["step"] == 20 and config["model"]["initialised_from"] == str(source_dir)
    trained = load_file(str(out / "checkpoint" / "model.safetensors"))
    assert all(k in trained for k in new) and any(not torch.equal(trained[k], weights[k]) for k in new)

    with pytest.raises(CheckpointError, match=r"shape mismatch: .* in the file vs .* in the model"):
        run_training("diffusion", SMOKE, data=str(tiny), out=tmp_path / "wide", init=source_dir, progress=False,
                     overrides={"model.denoiser.width": 32})
    with pytest.raises(ChairsGenError, match="choose one"):
        run_training("diffusion", SMOKE, data=str(tiny), out=out, init=source_dir, resume=True, progress=False)
    result = run_cli("train", "prior", "--config", str(ROOT / "training" / "prior.toml"), "--data", str(tiny),
                     "--out", str(tmp_path / "p"), "--init", str(source_dir))
    assert result.returncode == 2 and "--init is for diffusion runs" in result.stderr


def test_bad_recipes_are_one_line_errors(tiny, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text().replace("lr = 2e-3", "learning_rate = 2e-3"))
    result = run_cli("train", "diffusion", "--config", str(bad), "--data", str(tiny), "--out", str(tmp_path / "r"))
    assert result.returncode == 2 and "unknown key(s) learning_rate" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = run_cli("train", "prior", "--config", str(SMOKE), "--data", str(tiny), "--out", str(tmp_path / "r"))
    assert result.returncode == 2 and "a diffusion recipe, not prior" in result.stderr


@pytest.mark.parametrize("encoder_norm", ["batch", "layer"])
def test_two_ddp_processes_give_the_gradient_of_one(tiny, tmp_path, encoder_norm):
    script = str(ROOT / "tests" / "ddp_gradients.py")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    single = subprocess.run([sys.executable, script, str(SMOKE), str(tiny), str(tmp_path / "one.safetensors"), "8",
                             encoder_norm], capture_output=True, text=True, env=env)
    assert single.returncode == 0, single.stderr
    double = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
                             "--standalone",  # a free port of its own: a fixed one may still be held
                             script, str(SMOKE), str(tiny), str(tmp_path / "two.safetensors"), "8", encoder_norm],
                            capture_output=True, text=True, env=env)
    assert double.returncode == 0, double.stderr[-2000:]
    one, two = load_file(str(tmp_path / "one.safetensors")), load_file(str(tmp_path / "two.safetensors"))
    assert one.keys() == two.keys() and len(one) > 20
    assert any("running_var" in name for name in one) == (encoder_norm == "batch")
    for name in one:
        torch.testing.assert_close(two[name], one[name], rtol=1e-4, atol=1e-6, msg=name)


def test_torchrun_training_reports_once_and_saves_the_run(tiny, tmp_path):
    """The README's data-parallel command: every rank trains, one reports and writes."""
    out = tmp_path / "ddp"
    result = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
                             "-m", "chairs_gen.train", "diffusion", "--config", str(SMOKE), "--data", str(tiny),
                             "--out", str(out), "--set", "train.steps=6", "train.validate=false"],
                            capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert result.returncode == 0, result.stderr[-2000:]
    reports = [line for line in result.stdout.splitlines() if line.startswith("last: ")]
    assert len(reports) == 1 and reports[0].startswith("last: step 6,"), result.stdout
    assert max(losses(out)) == 6
    model, _ = load_checkpoint(out / "checkpoint", "diffusion")  # the kind, and the weights against the config
    assert isinstance(model, PoseDiffusion)


def test_overrides_reach_nested_tables():
    from chairs_gen.train.config import load_recipe

    recipe = load_recipe(ROOT / "training" / "diffusion.toml", {"model.encoder.norm": "layer", "train.steps": 7})
    assert recipe.model["encoder"]["norm"] == "layer" and recipe.train.steps == 7
    assert recipe.model["encoder"]["radii"] == load_recipe(ROOT / "training" / "diffusion.toml").model["encoder"]["radii"]
    with pytest.raises(ChairsGenError, match="--set model.steps.x: steps is a value, not a table"):
        load_recipe(ROOT / "training" / "diffusion.toml", {"model.steps.x": 1})


@pytest.mark.parametrize("path", sorted((ROOT / "training").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_recipe_loads_and_builds(path):
    from chairs_gen.body.params import BodyParams
    from chairs_gen.train.config import load_recipe

    recipe = load_recipe(path)
    if recipe.kind == "diffusion":
        from chairs_gen.models.pose_diffusion import build_pose_diffusion

        model = build_pose_diffusion(recipe.model, BodyParams.identity(4), ["sit_upright"])
        assert sum(p.numel() for p in model.parameters()) > 10_000
        # the recipes of our models end at noise, as the samplers start; the smoke run is for tests, and
        # the SceneDiffuser baseline keeps SceneDiffuser's schedule (it diverges on ours)
        if path.name not in ("smoke.toml", "diffusion_scenediffuser.toml"):
            assert model.schedule.terminal_snr < 1e-3 and model.sampling.guidance_min_alpha_cumprod > 0
        if path.name == "diffusion_scenediffuser.toml":
            assert model.schedule.terminal_snr > 1 and model.sampling.steps == 20
    else:
        from chairs_gen.models.prior import InteractionPrior, PriorConfig

        InteractionPrior(PriorConfig.from_dict(recipe.model))


def test_a_model_carries_its_sampling_defaults_and_the_user_overrides_them():
    from chairs_gen.body.params import BodyParams
    from chairs_gen.models.pose_diffusion import PoseDiffusion, build_pose_diffusion
    from chairs_gen.sampling import SAMPLERS, SampleSettings, sampler_and_guidance
    from chairs_gen.train.config import load_recipe

    table = load_recipe(ROOT / "training" / "smoke.toml").model
    plain = build_pose_diffusion(table, BodyParams.identity(4), ["sit_upright"])
    assert SampleSettings().for_model(plain).steps == 20  # a config naming none: DDIM-20, guided everywhere
    assert SampleSettings().for_model(plain).guidance_min_alpha_cumprod == 0.0
    assert SampleSettings().for_model(plain).temperature == 1.0  # the model's own distribution
    own = {**table, "sampling": {"steps": 50, "guidance_min_alpha_cumprod": 0.6, "temperature": 0.7}}
    model = build_pose_diffusion(own, BodyParams.identity(4), ["sit_upright"])
    rebuilt = PoseDiffusion.from_description(model.describe())  # what a checkpoint's config.json gives back
    resolved = SampleSettings(n=3).for_model(rebuilt)
    assert (resolved.steps, resolved.guidance_min_alpha_cumprod, resolved.temperature, resolved.n) == (50, 0.6, 0.7, 3)
    chosen = SampleSettings(steps=7, guidance_min_alpha_cumprod=0.0, temperature=1.0).for_model(rebuilt)
    assert (chosen.steps, chosen.guidance_min_alpha_cumprod, chosen.temperature) == (7, 0.0, 1.0)
    # the sampler built for the settings draws at the model's temperature, either kind
    for kind in SAMPLERS:
        sampler, _ = sampler_and_guidance(rebuilt, None, None, None, replace(resolved, sampler=kind, guidance=False))
        assert sampler.temperature == 0.7
    # guidance gated to the low-noise steps pushes at each schedule step there; ungated, once per DDIM jump
    gated = sampler_and_guidance(rebuilt, None, None, None, replace(resolved, guidance=False))[0]
    ungated = sampler_and_guidance(rebuilt, None, None, None, replace(chosen, guidance=False))[0]
    assert (gated.guidance_per_step, ungated.guidance_per_step) == (True, False)
    # the translation's own temperature: the user's, else the model's, else the temperature
    assert (resolved.translation_temperature, SampleSettings(temperature=0.4).for_model(rebuilt).translation_temperature) == (0.7, 0.4)
    split = build_pose_diffusion({**table, "sampling": {"temperature": 0.5, "translation_temperature": 1.0}},
                                 BodyParams.identity(4), ["sit_upright"])
    split = PoseDiffusion.from_description(split.describe())
    settings = SampleSettings().for_model(split)
    assert (settings.temperature, settings.translation_temperature) == (0.5, 1.0)
    assert SampleSettings(translation_temperature=0.2).for_model(split).translation_temperature == 0.2
    assert SampleSettings(temperature=0.9).for_model(split).translation_temperature == 1.0
    for kind in SAMPLERS:
        sampler, _ = sampler_and_guidance(split, None, None, None, replace(settings, sampler=kind, guidance=False))
        tokenizer = split.tokenizer
        assert sampler.temperature.shape == (tokenizer.num_tokens, tokenizer.token_dim)
        # 1 on the body translation's 3 entries (the token after the rotations' first 3), 0.5 on every other
        assert sampler.temperature[tokenizer.num_rotations, :3].tolist() == [1.0, 1.0, 1.0]
        assert (sampler.temperature == 1.0).sum() == 3 and (sampler.temperature == 0.5).sum() == sampler.temperature.numel() - 3
    # two that agree are one number
    assert split.sampling_temperature(0.6, 0.6) == 0.6 and split.sampling_temperature(0.6, None) == 0.6
    with pytest.raises(ChairsGenError, match="temperature must be finite and > 0"):
        build_pose_diffusion({**table, "sampling": {"translation_temperature": -1.0}}, BodyParams.identity(4), ["sit_upright"])
    with pytest.raises(ChairsGenError, match=r"\[model.sampling\].translation_temperature: expected a number"):
        build_pose_diffusion({**table, "sampling": {"translation_temperature": "warm"}}, BodyParams.identity(4), ["sit_upright"])
    as_int = build_pose_diffusion({**table, "sampling": {"translation_temperature": 1}}, BodyParams.identity(4), ["sit_upright"])
    assert type(as_int.sampling.translation_temperature) is float
    with pytest.raises(ChairsGenError, match="temperature must be finite and > 0"):
        SampleSettings(translation_temperature=float("nan"))
    with pytest.raises(ChairsGenError, match="temperature must be finite and > 0"):  # settings take numbers only
        SampleSettings(temperature=torch.tensor(0.5))
    for bad, message in ((0.0, "must be finite and > 0"), (float("inf"), "must be finite and > 0"),
                         ("warm", "expected a number")):
        with pytest.raises(ChairsGenError, match=message):
            build_pose_diffusion({**table, "sampling": {"temperature": bad}}, BodyParams.identity(4), ["sit_upright"])
    with pytest.raises(ChairsGenError, match="temperature must be finite and > 0"):
        SampleSettings(temperature=-0.5)
    with pytest.raises(ChairsGenError, match=r"\[model.sampling\]: unknown key\(s\) step"):
        build_pose_diffusion({**table, "sampling": {"step": 50}}, BodyParams.identity(4), ["sit_upright"])
    with pytest.raises(ChairsGenError, match=r"steps must lie in \[1, "):
        build_pose_diffusion({**table, "sampling": {"steps": 10_000}}, BodyParams.identity(4), ["sit_upright"])


def test_the_prediction_type_is_part_of_the_model():
    from chairs_gen.body.params import BodyParams
    from chairs_gen.models.diffusion import EpsilonFromV
    from chairs_gen.models.pose_diffusion import PoseDiffusion, build_pose_diffusion
    from chairs_gen.train.config import load_recipe

    table = load_recipe(ROOT / "training" / "smoke.toml").model
    plain = build_pose_diffusion(table, BodyParams.identity(4), ["sit_upright"])
    assert plain.config.prediction == "epsilon" and plain.eps_model() is plain.denoiser
    v_model = build_pose_diffusion({**table, "prediction": "v"}, BodyParams.identity(4), ["sit_upright"])
    rebuilt = PoseDiffusion.from_description(v_model.describe())  # what a checkpoint's config.json gives back
    assert rebuilt.config.prediction == "v" and isinstance(rebuilt.eps_model(), EpsilonFromV)
    with pytest.raises(ChairsGenError, match="unknown prediction 'x0'"):
        build_pose_diffusion({**table, "prediction": "x0"}, BodyParams.identity(4), ["sit_upright"])


def test_the_translation_weight_scales_the_placement_error_alone(tiny):
    from chairs_gen.train.config import load_recipe
    from chairs_gen.train.tasks import DiffusionTask

    for layout in ("per_joint", "flat"):
        recipe = load_recipe(SMOKE, {"model.translation_weight": 4.0, "model.tokenizer.layout": layout})
        task = DiffusionTask(recipe, tiny)
        model, tok = task.model, task.model.tokenizer
        # the entries that only a change of transl moves are the ones weighted 4
        params = task.train_set.body_params()
        moved = task.train_set.body_params()
        moved.transl += torch.tensor([0.3, -0.2, 0.1])
        changed = (tok.encode(moved, normalise=False) != tok.encode(params, normalise=False)).any(0)
        assert torch.equal(changed, model.loss_weights == 4.0)
        assert int(changed.sum()) == 3 and bool((model.loss_weights[~changed] == tok.valid[~changed].float()).all())
        # the training loss of a network exact except for an error of 1 on transl: the weighted mean of squares
        batch = task.collate([task.train_set[i] for i in range(2)])
        draws = model.draws(2, torch.Generator().manual_seed(0))

        class ExactButTransl(torch.nn.Module):
            def forward(self, x_t, t, condition, **kwargs):
                return draws["noise"] + tok.translation.float()

        model.denoiser = ExactButTransl()
        loss, metrics = model(batch, draws)
        entries = int(tok.valid.sum())
        assert float(metrics["diffusion_loss"]) == pytest.approx(3 * 4.0 / (entries - 3 + 3 * 4.0))
    with pytest.raises(ChairsGenError, match="translation_weight must be > 0"):
        DiffusionTask(load_recipe(SMOKE, {"model.translation_weight": 0.0}), tiny)


def test_the_joint_loss_measures_the_predicted_bodys_joints(tiny, open_body):
    from chairs_gen.body.params import BodyParams
    from chairs_gen.body.skeleton import BODY_JOINTS, SMPLX_JOINT_NAMES
    from chairs_gen.models.joint_loss import JOINT_SCALE
    from chairs_gen.train.config import load_recipe
    from chairs_gen.train.tasks import DiffusionTask

    task = DiffusionTask(load_recipe(SMOKE, {"model.joint_loss_weight": 2.0}), tiny)
    model, tok = task.model, task.model.tokenizer
    assert model.joint_loss is not None  # the task posed it with the data's body (the open one)
    # the loss's joints of a body's tokens are the body model's own 22 joints
    params = BodyParams.identity(3)
    params.transl = torch.tensor([[0.1, 0.2, 0.9], [0.0, -0.3, 0.5], [0.4, 0.0, 0.0]])
    turn = torch.linalg.matrix_exp(torch.tensor([[0.0, -0.8, 0.0], [0.8, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    params.global_orient = turn.expand(3, 3, 3).clone()
    params.body_pose[:, 2] = turn  # spine1 bent too (body_pose starts at joint 1)
    posed = open_body(params).joints[:, :BODY_JOINTS]
    assert torch.allclose(model.joint_loss.joints(tok.encode(params)), posed, atol=1e-5)

    batch = task.collate([task.train_set[i] for i in range(4)])
    draws = model.draws(4, torch.Generator().manual_seed(0))
    abar = model.schedule.alphas_cumprod[draws["t"]]

    def network_off_by(offset):
        class OffBy(torch.nn.Module):
            def forward(self, x_t, t, condition, **kwargs):
                return draws["noise"] + offset
        return OffBy()

    # a noise error of c on the translation's entries moves every joint by the same vector: the
    # predicted x0's transl is off by sqrt((1 - abar) / abar) c std per axis, so the loss is
    # mean(abar x that squared / JOINT_SCALE^2) = mean(1 - abar) c^2 |std|^2 / JOINT_SCALE^2
    c = 0.5
    model.denoiser = network_off_by(c * tok.translation.float())
    loss, metrics = model(batch, draws)
    transl_std = tok.std[tok.translation]
    expected = float((1 - abar).mean()) * c**2 * float((transl_std**2).sum()) / JOINT_SCALE**2
    assert float(metrics["joint_loss"]) == pytest.approx(expected, rel=1e-4)
    model.config.joint_loss_weight = 0.0  # the rest of the loss, as a model without the joint loss has it
    rest, rest_metrics = model(batch, draws)
    assert "joint_loss" not in rest_metrics
    assert float((loss - rest).detach()) == pytest.approx(2.0 * expected, rel=1e-4)
    model.config.joint_loss_weight = 2.0
    # an error on the right wrist's rotation moves none of the 22 joints: the token loss sees it, this not
    wrist = torch.zeros_like(tok.std)
    wrist[SMPLX_JOINT_NAMES.index("right_wrist"), :6] = 0.5
    model.denoiser = network_off_by(wrist)
    _, metrics = model(batch, draws)
    assert float(metrics["diffusion_loss"]) > 1e-3 and float(metrics["joint_loss"]) < 1e-8
    # the same on the left knee moves the left ankle and foot
    knee = torch.zeros_like(tok.std)
    knee[SMPLX_JOINT_NAMES.index("left_knee"), :6] = 0.5
    model.denoiser = network_off_by(knee)
    _, metrics = model(batch, draws)
    assert float(metrics["joint_loss"]) > 1e-4

    plain = DiffusionTask(load_recipe(SMOKE), tiny).model
    assert plain.joint_loss is None and "joint_loss" not in plain(batch, draws)[1]
    plain.config.joint_loss_weight = 1.0
    with pytest.raises(ChairsGenError, match="attach the body model"):
        plain(batch, draws)
    with pytest.raises(ChairsGenError, match="joint_loss_weight must be >= 0"):
        DiffusionTask(load_recipe(SMOKE, {"model.joint_loss_weight": -1.0}), tiny)


def test_prior_trains_loads_and_evaluates(tiny, tmp_path):
    from chairs_gen.eval.prior import evaluate_prior
    from chairs_gen.models.prior import InteractionPrior
    from chairs_gen.train.checkpoint import load_model

    recipe = ROOT / "training" / "prior.toml"
    run_training("prior", recipe, data=str(tiny), out=tmp_path / "prior", progress=False,
                 overrides={"train.steps": 6, "train.batch_size": 8, "train.log_every": 3})
    kind, prior = load_model(tmp_path / "prior" / "checkpoint")
    assert kind == "prior" and isinstance(prior, InteractionPrior) and not prior.training
    result = evaluate_prior(tmp_path / "prior" / "checkpoint", tiny, "test")
    assert result["pairs"] == 24 and 0.0 <= result["auroc"] <= 1.0
    assert result["score_real"] > 0 and result["score_perturbed"] > 0
    # the command line measures a prior checkpoint the same way, with the same negatives
    out = tmp_path / "prior.json"
    cli = run_cli("evaluate", "--checkpoint", str(tmp_path / "prior" / "checkpoint"), "--data", str(tiny),
                  "--json", str(out), "--quiet")
    assert cli.returncode == 0, cli.stderr
    assert f"AUROC {result['auroc']:.3f}" in cli.stdout
    assert json.loads(out.read_text())["score_real"] == pytest.approx(result["score_real"])
    # one test object: its own AUROC is the split's
    assert list(result["objects"].values()) == [{"pairs": 24, "auroc": pytest.approx(result["auroc"])}]
    # an ensemble of the prior with itself is the same scorer (up to its float16 weights), read
    # through the ensemble's own format
    cli = run_cli("ensemble", str(tmp_path / "prior" / "checkpoint"), str(tmp_path / "prior" / "checkpoint"),
                  "--out", str(tmp_path / "pair"))
    assert cli.returncode == 0, cli.stderr
    pair = evaluate_prior(tmp_path / "pair", tiny, "test")
    assert pair["score_real"] == pytest.approx(result["score_real"], rel=1e-2)
    assert pair["score_perturbed"] == pytest.approx(result["score_perturbed"], rel=1e-2)
    cli = run_cli("evaluate", "--checkpoint", str(tmp_path / "prior" / "checkpoint"), "--data", str(tiny),
                  "--plausible-negatives", "--json", str(out), "--quiet")
    assert cli.returncode == 0, cli.stderr
    measured = json.loads(out.read_text())
    assert 0.0 <= measured["negatives_plausible"] <= 1.0 and 0.0 <= measured["real_plausible"] <= 1.0
    assert f"all | 24 | {result['auroc']:.3f} | {measured['negatives_plausible']:.1%}" in cli.stdout
    cli = run_cli("evaluate", "--checkpoint", str(tmp_path / "prior" / "checkpoint"), "--data", str(tiny),
                  "--prior", str(tmp_path / "prior" / "checkpoint"))
    assert cli.returncode == 2 and "itself a prior" in cli.stderr and "Traceback" not in cli.stderr
    for option in ("--temperature", "--translation-temperature"):  # a prior is not sampled
        cli = run_cli("evaluate", "--checkpoint", str(tmp_path / "prior" / "checkpoint"), "--data", str(tiny),
                      option, "0.5")
        assert cli.returncode == 2 and "a prior is not sampled" in cli.stderr and "Traceback" not in cli.stderr
    run_training("diffusion", SMOKE, data=str(tiny), out=tmp_path / "d", progress=False,
                 overrides={"train.steps": 2, "train.validate": False})
    with pytest.raises(ChairsGenError, match="not an interaction prior"):
        evaluate_prior(tmp_path / "d" / "checkpoint", tiny)
    cli = run_cli("evaluate", "--checkpoint", str(tmp_path / "d" / "checkpoint"), "--data", str(tiny),
                  "--plausible-negatives")
    assert cli.returncode == 2 and "measures an interaction prior" in cli.stderr and "Traceback" not in cli.stderr


def test_config_tables_check_numbers_and_flags_whose_default_is_none():
    """A `float | None` or `bool | None` field is checked by its declared type, as one with a
    number or flag default is; None stays None, and fields of other types are left alone."""
    from dataclasses import dataclass

    from chairs_gen.configs import config_from_dict

    @dataclass
    class Table:
        scale: float | None = None
        flag: bool | None = None
        name: str | None = None

    assert config_from_dict(Table, {"scale": 2, "flag": True, "name": "x"}, "[t]") == Table(2.0, True, "x")
    assert type(config_from_dict(Table, {"scale": 2}, "[t]").scale) is float
    assert config_from_dict(Table, {"scale": None, "flag": None}, "[t]") == Table()
    with pytest.raises(ChairsGenError, match=r"\[t\].scale: expected a number, got 'big'"):
        config_from_dict(Table, {"scale": "big"}, "[t]")
    with pytest.raises(ChairsGenError, match=r"\[t\].scale: expected a number, got True"):
        config_from_dict(Table, {"scale": True}, "[t]")
    with pytest.raises(ChairsGenError, match=r"\[t\].flag: expected true/false, got 1"):
        config_from_dict(Table, {"flag": 1}, "[t]")
