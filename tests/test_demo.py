"""`chairs-gen demo` with the shipped models: a summary row per object and state, a recording."""

from __future__ import annotations

import math

from conftest import assert_verified, rerun_rrd, run_cli

from chairs_gen.demo import DEMO_OBJECTS, DEMO_OVERSAMPLE
from chairs_gen.sampling import SampleSettings, default_model_dir


def test_the_shipped_models_are_installed_and_small():
    total = 0
    for kind in ("diffusion", "prior"):
        folder = default_model_dir(kind)
        assert (folder / "config.json").is_file() and (folder / "model.safetensors").is_file()
        assert not (folder / "training_state.safetensors").exists()  # weights only
        total += sum(f.stat().st_size for f in folder.iterdir())
    assert total < 25 * 2 ** 20


def test_demo_writes_a_recording_and_a_summary(tmp_path):
    rrd = tmp_path / "demo.rrd"
    result = run_cli("demo", "--rrd", str(rrd), "--n", "2", "--quiet")
    assert result.returncode == 0, result.stderr
    defaults = SampleSettings()  # the demo samples as `sample` does by default, with its own oversampling
    per_round = math.ceil(2 * DEMO_OVERSAMPLE)
    rows = [line for line in result.stdout.splitlines() if line.startswith("| ") and "object" not in line]
    assert len(rows) == sum(len(states) for _, _, states in DEMO_OBJECTS)
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        drawn, kept = int(cells[2]), int(cells[3])
        # n x the demo's oversample a round, another while fewer than 2 have passed, up to the default rounds
        rounds = drawn // per_round
        assert drawn == rounds * per_round and 1 <= rounds <= defaults.max_rounds
        assert 1 <= kept <= 2 and (kept == 2 or rounds == defaults.max_rounds)
    assert rrd.stat().st_size > 100_000 and f"rerun {rrd}" in result.stdout
    # the blueprint's text view can show one document only: exactly one under /score_table
    assert_verified(rrd)
    chunks = rerun_rrd("print", rrd).stdout
    tables = {line.split(" - ")[1] for line in chunks.splitlines()
              if " - /score_table" in line and "TextDocument:text" in line}
    assert tables == {"/score_table"}


def test_the_shipped_model_sits_higher_on_a_higher_seat():
    """The denoiser must see the object: its sampled pelvis height follows the seat height. (A
    model whose object tokens were nearly constant sampled the same height, 0.63 m, on a 0.47 m
    stool and a 0.68 m bar stool; with batch norm but SceneDiffuser's schedule, whose x_T keeps
    0.78 x0 and so pulls samples toward the training mean, the height rose by 0.6 x the seat's.
    The model shipped at 3,000 steps: 1.14 x; at 6,000 steps: 1.44 x, 1.46 x at temperature 0.7, 1.44 x at 0.6 with the translation at 1;
    at 12,000 steps: 1.38 x.)"""
    from chairs_gen.objects.procedural import generate_object
    from chairs_gen.sampling import SampleSettings, load_sampling_models, sample_interactions

    models = load_sampling_models(use_prior=False)
    heights = {}
    for family, index in (("stool", 0), ("bar_stool", 1)):
        obj = generate_object(family, seed=0, index=index)
        settings = SampleSettings(n=32, guidance=False, filter=False, seed=0)
        samples = sample_interactions(models.model, models.body, obj, obj.state({}), settings,
                                      num_points=models.num_points)
        heights[family] = (obj.metadata["dimensions"]["seat_height"], float(samples.params.transl[:, 2].mean()))
    (low_seat, low_pelvis), (high_seat, high_pelvis) = heights["stool"], heights["bar_stool"]
    assert high_seat - low_seat > 0.15
    # The mean over 32 samples has a standard error of about 1.5 cm.
    assert high_pelvis - low_pelvis > 0.8 * (high_seat - low_seat)
