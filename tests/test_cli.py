"""The `chairs-gen` command as a user runs it."""

import json
import shutil
import subprocess
import sys

import pytest

from conftest import assert_verified, rerun_rrd, run_cli

SUBCOMMANDS = [[], ["objects"], ["objects", "generate"], ["objects", "info"], ["objects", "view"],
               ["data"], ["data", "synth"], ["data", "info"]]


@pytest.mark.parametrize("words", SUBCOMMANDS)
def test_help_on_every_subcommand(words):
    result = run_cli(*words, "--help")
    assert result.returncode == 0 and "usage: chairs-gen" in result.stdout


def test_console_script_is_installed():
    script = shutil.which("chairs-gen") or str(__import__("pathlib").Path(sys.executable).parent / "chairs-gen")
    result = subprocess.run([script, "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and "chairs-gen" in result.stdout


def test_generate_is_deterministic_and_info_json_has_the_keys(tmp_path):
    for name in ("a", "b"):
        result = run_cli("objects", "generate", "--out", str(tmp_path / name), "--n", "10", "--seed", "7", "--quiet")
        assert result.returncode == 0, result.stderr
    folders = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert len(folders) == 10 and folders == sorted(p.name for p in (tmp_path / "b").iterdir())
    for folder in folders:
        for file in ("object.urdf", "object.json"):
            assert (tmp_path / "a" / folder / file).read_bytes() == (tmp_path / "b" / folder / file).read_bytes()
    office = next(f for f in folders if f.startswith("office_chair"))
    result = run_cli("objects", "info", str(tmp_path / "a" / office), "--json", "--state", "seat_lift=0.01")
    info = json.loads(result.stdout)
    assert {"parts", "joints", "bbox", "seat_height", "family"} <= set(info)
    assert info["family"] == "office_chair"
    lift = next(j for j in info["joints"] if j["name"] == "seat_lift")
    assert lift["value"] == pytest.approx(0.01) and lift["type"] == "prismatic"


def test_generate_restricted_to_families(tmp_path):
    result = run_cli("objects", "generate", "--out", str(tmp_path), "--n", "4", "--family", "sofa", "bench", "--quiet")
    assert result.returncode == 0
    families = sorted(json.loads((p / "object.json").read_text())["family"] for p in tmp_path.iterdir())
    assert families == ["bench", "bench", "sofa", "sofa"]
    bad = run_cli("objects", "generate", "--out", str(tmp_path), "--n", "1", "--family", "throne")
    assert bad.returncode == 2


def test_list_options_add_up_when_given_more_than_once(tmp_path):
    from chairs_gen.cli import build_parser
    from chairs_gen.objects.procedural import generate_object, write_object

    parser = build_parser()
    train = parser.parse_args(["train", "diffusion", "--config", "c.toml", "--set", "train.steps=10",
                               "--set", "train.lr=1e-4", "train.seed=3"])
    assert train.set == ["train.steps=10", "train.lr=1e-4", "train.seed=3"]
    assert parser.parse_args(["train", "diffusion", "--config", "c.toml"]).set == []
    synth = ["data", "synth", "--recipe", "chairs-like", "--out", "o", "--split", "val", "--split", "test", "train"]
    assert parser.parse_args(synth).split == ["val", "test", "train"]
    assert parser.parse_args(synth[:6]).split is None  # every split
    compare = ["compare", "--data", "d", "--out", "o", "--run", "a=x", "--run", "b=y"]
    assert parser.parse_args(compare).run == ["a=x", "b=y"]
    # a default list is replaced, not added to
    assert parser.parse_args([*compare, "--variant", "plain", "--variant", "guided"]).variant == ["plain", "guided"]
    evaluate = ["evaluate", "--checkpoint", "c", "--data", "d"]
    assert parser.parse_args([*evaluate, "--variant", "filtered"]).variant == ["filtered"]
    # and the default list itself is left as it was by the parse before
    assert parser.parse_args(evaluate).variant == ["plain", "guided", "filtered", "guided+filtered"]
    # as a user runs it: both joints of a state given flag by flag are set
    folder = write_object(generate_object("office_chair", 0), tmp_path)
    result = run_cli("objects", "info", str(folder), "--json", "--state", "seat_lift=0.02", "--state", "back_recline=0.2")
    values = {joint["name"]: joint.get("value") for joint in json.loads(result.stdout)["joints"]}
    assert values["seat_lift"] == pytest.approx(0.02) and values["back_recline"] == pytest.approx(0.2)


def test_view_writes_a_verified_recording_with_a_sweep(tmp_path):
    from chairs_gen.objects.procedural import generate_object, write_object

    folder = write_object(generate_object("recliner", 0), tmp_path)
    rrd = tmp_path / "recliner.rrd"
    result = run_cli("objects", "view", str(folder), "--rrd", str(rrd), "--sweep", "footrest_swing", "--steps", "5")
    assert result.returncode == 0, result.stderr
    assert_verified(rrd)
    printed = rerun_rrd("print", rrd, "-vv").stdout
    assert "index_name: sweep" in printed  # the sweep timeline
    assert "/object/footrest/mesh" in printed and "Mesh3D:vertex_positions" in printed
