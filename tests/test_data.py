"""Synthetic recipes, the prepared-dataset format and its loader."""

import json
import re

import numpy as np
import pytest
import torch

from chairs_gen.data import PreparedDataset, read_manifest, synthesize_dataset
from chairs_gen.errors import ChairsGenError
from conftest import run_cli


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, open_body):
    out = tmp_path_factory.mktemp("ds") / "chairs"
    synthesize_dataset("chairs-like", out, open_body, objects=4, per_object=3, seed=1)
    return out


def test_manifest_and_shards(dataset):
    manifest = read_manifest(dataset)
    assert manifest["recipe"] == "chairs-like" and manifest["format_version"] == 1
    assert sum(manifest["counts"].values()) == sum(s["count"] for s in manifest["shards"]) == 12
    assert {o["split"] for o in manifest["objects"]} <= {"train", "val", "test"}
    for shard in manifest["shards"]:
        with np.load(dataset / shard["file"], allow_pickle=False) as data:  # no pickle anywhere
            assert data["body_pose"].shape == (shard["count"], 63) and data["program"].dtype.kind == "U"
        assert (dataset / "objects" / shard["object_id"] / "object.urdf").exists()


def test_samples_are_in_the_canonical_frame_on_the_seat(dataset, open_body):
    from chairs_gen.body import BodyParams

    ds = PreparedDataset(dataset, "train", num_points=512)
    assert len(ds) > 0
    sample = ds[0]
    assert sample["points"].shape == (512, 3) and sample["part_labels"].shape == (512,)
    assert sample["joint_mask"].sum() == ds.object(sample["object_id"]).num_joints
    body = BodyParams(**{k: v[None] for k, v in sample["body"].items()})
    out = open_body(body)
    obj = ds.object(sample["object_id"])
    state = sample["joint_values"][: obj.num_joints]
    distance = obj.sdf(out.vertices, state)
    assert float(distance.min()) > -0.02  # as generated: no deep penetration
    assert float(distance.min()) < 0.02  # and touching the object
    batch = torch.utils.data.default_collate([ds[i] for i in range(min(3, len(ds)))])
    assert batch["points"].shape[0] == min(3, len(ds))


def test_resume_keeps_completed_shards_and_is_deterministic(dataset, open_body, tmp_path):
    shard = dataset / read_manifest(dataset)["shards"][0]["file"]
    stamp = shard.stat().st_mtime_ns
    synthesize_dataset("chairs-like", dataset, open_body, objects=4, per_object=3, seed=1)
    assert shard.stat().st_mtime_ns == stamp
    again = tmp_path / "again"
    synthesize_dataset("chairs-like", again, open_body, objects=2, per_object=3, seed=1)
    first = read_manifest(dataset)["shards"][0]
    with np.load(dataset / first["file"]) as a, np.load(again / first["file"]) as b:
        np.testing.assert_array_equal(a["transl"], b["transl"])


def test_parallel_workers_write_the_same_objects(dataset, open_body, tmp_path):
    parallel = tmp_path / "parallel"
    manifest = synthesize_dataset("chairs-like", parallel, open_body, objects=4, per_object=3, seed=1, workers=2)
    serial = read_manifest(dataset)
    assert manifest["objects"] == serial["objects"] and manifest["provenance"]["workers"] == 2
    assert [s["count"] for s in manifest["shards"]] == [s["count"] for s in serial["shards"]]
    for shard in manifest["shards"]:  # every shard is a complete, loadable one
        with np.load(parallel / shard["file"], allow_pickle=False) as data:
            assert len(data["transl"]) == shard["count"] == 3


def test_one_split_alone_writes_the_full_builds_shards(dataset, open_body, tmp_path):
    full = read_manifest(dataset)
    last = full["objects"][-1]  # seeded by its place (the last), which a build of its split alone must keep
    alone = tmp_path / "alone"
    manifest = synthesize_dataset("chairs-like", alone, open_body, objects=4, per_object=3, seed=1,
                                  splits=[last["split"]])
    assert manifest["objects"] == [o for o in full["objects"] if o["split"] == last["split"]]
    assert sorted(p.name for p in (alone / "objects").iterdir()) == sorted(o["id"] for o in manifest["objects"])
    assert manifest["counts"] == {s: n if s == last["split"] else 0 for s, n in full["counts"].items()}
    for shard in manifest["shards"]:
        with np.load(alone / shard["file"]) as a, np.load(dataset / shard["file"]) as b:
            for key in ("transl", "body_pose", "joint_values"):
                np.testing.assert_array_equal(a[key], b[key])
    # a second split's run into the same folder adds to the manifest, not replaces it
    other = next(o["split"] for o in full["objects"] if o["split"] != last["split"])
    both = synthesize_dataset("chairs-like", alone, open_body, objects=4, per_object=3, seed=1, splits=[other])
    assert both["objects"] == [o for o in full["objects"] if o["split"] in (last["split"], other)]
    assert both["counts"] == {s: n if s in (last["split"], other) else 0 for s, n in full["counts"].items()}
    with pytest.raises(ChairsGenError, match="no test split"):  # couch-like is all training objects
        synthesize_dataset("couch-like", tmp_path / "couch", open_body, objects=1, per_object=3, splits=["test"])


def test_cli_info_and_bad_input(dataset, tmp_path):
    info = json.loads(run_cli("data", "info", str(dataset), "--json").stdout)
    assert sum(info["counts"].values()) == 12 and sum(info["programs"].values()) == 12
    bad = run_cli("data", "info", str(tmp_path))
    assert bad.returncode == 2 and "not a prepared dataset" in bad.stderr and "Traceback" not in bad.stderr
    with pytest.raises(ChairsGenError, match="unknown split"):
        PreparedDataset(dataset, "holdout")
    # a manifest that is JSON of the right version but lacks what a dataset needs
    (tmp_path / "manifest.json").write_text(json.dumps({"format_version": 1, "objects": []}))
    for command in (["data", "info", str(tmp_path)], ["data", "view", str(tmp_path), "--rrd", str(tmp_path / "x.rrd")]):
        bad = run_cli(*command)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr
        assert "incomplete, without body, counts, shards" in bad.stderr
    assert not (tmp_path / "x.rrd").exists()
    # an object of another split: the error says which
    manifest = read_manifest(dataset)
    train = next(o["id"] for o in manifest["objects"] if o["split"] == "train")
    other = next(s for s in ("val", "test") if manifest["counts"].get(s))
    bad = run_cli("data", "view", str(dataset), "--split", other, "--object", train, "--rrd", str(tmp_path / "x.rrd"))
    assert bad.returncode == 2 and f"it is in the train split: --split train" in bad.stderr, bad.stderr


def test_couch_like_is_three_rigid_chairs_and_a_sofa():
    from chairs_gen.data.recipes import RECIPES, _objects

    objects = _objects(RECIPES["couch-like"], 4, seed=0)
    assert all(obj.num_joints == 0 and split == "train" for obj, split in objects)
    families = sorted(obj.family for obj, _ in objects)
    assert families.count("sofa") == 1 and len(families) == 4
    assert RECIPES["couch-like"].objects * RECIPES["couch-like"].per_object == \
        RECIPES["chairs-like"].objects * RECIPES["chairs-like"].per_object  # the same number of interactions


def test_chairs_like_split_is_by_object_70_10_20():
    from chairs_gen.data.recipes import RECIPES, _objects

    splits = [split for _, split in _objects(RECIPES["chairs-like"], 20, seed=0)]
    assert (splits.count("train"), splits.count("val"), splits.count("test")) == (14, 2, 4)


def test_articulated_test_holds_only_articulated_objects_no_chairs_like_set_has(capsys):
    from chairs_gen.cli import build_parser
    from chairs_gen.data.recipes import RECIPES, _objects

    held_out = _objects(RECIPES["articulated-test"], 16, seed=0)
    assert len(held_out) == 16 and all(obj.num_joints > 0 and split == "test" for obj, split in held_out)
    assert len({obj.family for obj, _ in held_out}) >= 6  # every family that can move, not one of them
    chairs_like = {obj.name for obj, _ in _objects(RECIPES["chairs-like"], 60, seed=0)}
    assert not chairs_like & {obj.name for obj, _ in held_out}
    # the CLI spells the recipe names out (it does not import the recipes to parse): its help
    # offers exactly the recipes, each parses, and a name that is no recipe is refused
    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["data", "synth", "--help"])
    offered = re.search(r"--recipe \{([^}]*)\}", capsys.readouterr().out).group(1).split(",")
    assert sorted(offered) == sorted(RECIPES)
    for name in RECIPES:
        assert parser.parse_args(["data", "synth", "--recipe", name, "--out", "x"]).recipe == name
    with pytest.raises(SystemExit) as refused:
        parser.parse_args(["data", "synth", "--recipe", "no-such-recipe", "--out", "x"])
    assert refused.value.code == 2


class FixedYieldSynth:
    """Stands in for `Synthesizer`: every program converges at its own fixed rate (no solving)."""

    def __init__(self, rates: dict[str, float]):
        self.rates = rates

    def generate(self, obj, programs, n=None, seed=0):
        from chairs_gen.body.params import BodyParams
        from chairs_gen.interaction.synth.engine import SynthResult

        names = [p.name for p in programs]
        rng = np.random.default_rng(seed)
        valid = torch.tensor([rng.random() < self.rates[name] for name in names])
        b = len(names)
        eye = torch.eye(3).expand(b, 21, 3, 3)
        hands = torch.eye(3).expand(b, 15, 3, 3)
        params = BodyParams(torch.zeros(b, 3), torch.eye(3).expand(b, 3, 3), eye, hands, hands, torch.zeros(b, 10))
        return SynthResult(params, valid, torch.zeros(b), torch.zeros(b, 0), torch.zeros(b, obj.num_joints), names)


@pytest.mark.parametrize("per_object", [40, 3000])
def test_an_object_gets_its_whole_budget_even_a_large_one(per_object):
    """couch-like asks 3,000 per object: far more than one batch per program per round."""
    from chairs_gen.data.recipes import _generate_for_object
    from chairs_gen.interaction.synth import applicable_programs
    from chairs_gen.objects.procedural import generate_object

    obj = generate_object("dining_chair", seed=0, index=0)
    programs = applicable_programs(obj)
    rates = {p.name: 0.8 for p in programs}
    rates[programs[0].name] = 0.02  # one program that rarely converges: the others make up its share
    kept = _generate_for_object(FixedYieldSynth(rates), obj, per_object, seed=0)
    assert len(kept["program"]) == per_object
    counts = {name: int((kept["program"] == name).sum()) for name in rates}
    assert counts[programs[0].name] < per_object / len(programs)
    assert min(counts[p.name] for p in programs[1:]) >= per_object // len(programs)


def test_datasets_are_written_under_datasets_by_default(monkeypatch):
    """The design's layout: `data synth` writes datasets/RECIPE (where the recipes' [data] dir
    looks), `data prepare` datasets/SOURCE/prepared (beside the dataset's card)."""
    from chairs_gen import cli

    seen = {}
    monkeypatch.setattr(cli, "cmd_data_synth", lambda args: seen.setdefault("synth", args.out) and 0)
    monkeypatch.setattr(cli, "cmd_data_prepare", lambda args: seen.setdefault("prepare", args.out) and 0)
    assert cli.main(["data", "synth", "--recipe", "couch-like"]) == 0
    assert cli.main(["data", "prepare", "chairs", "--root", "r"]) == 0
    assert seen == {"synth": "datasets/couch-like", "prepare": "datasets/chairs/prepared"}
    seen.clear()
    cli.main(["data", "synth", "--recipe", "couch-like", "--out", "elsewhere"])
    assert seen == {"synth": "elsewhere"}
