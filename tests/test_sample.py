"""`chairs-gen sample` and `chairs-gen view`: candidates are drawn, scored, filtered and ranked as
documented; an open interaction is drawn from the model's head; the outputs round-trip; the
recording opens in the real viewer and shows the scene."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from conftest import RERUN, assert_verified, rerun_rrd, run_cli, sitting_params
from tiny_data import write_tiny_dataset

from chairs_gen.sampling import SampleSettings, covering_selection, load_samples, ranking_key
from chairs_gen.train import run_training

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    base = tmp_path_factory.mktemp("sample")
    data = write_tiny_dataset(base / "data")
    run_training("diffusion", ROOT / "training" / "smoke.toml", data=str(data), out=base / "run", progress=False,
                 overrides={"train.steps": 20, "train.validate": False})
    return data, base / "run" / "checkpoint"


def test_sample_filters_ranks_and_saves(trained, tmp_path):
    data, checkpoint = trained
    out = tmp_path / "s.npz"
    result = run_cli("sample", "--object", f"{data}:office_chair_0_002", "--state", "seat_lift=0.05",
                     "--checkpoint", str(checkpoint), "--n", "4", "--oversample", "4", "--max-penetration", "0.05",
                     "--max-contact", "0.05", "--selection", "best", "--out", str(out), "--seed", "3", "--temperature", "0.8",
                     "--translation-temperature", "1", "--quiet")
    assert result.returncode == 0, result.stderr
    params, scores, metadata = load_samples(out)
    report = metadata["report"]
    # 16 a round, another while fewer than 4 have passed, up to the 4 rounds of the default
    rounds = report["rounds"]
    assert report["drawn"] == 16 * rounds and report["kept"] == params.batch_size <= 4 and 1 <= rounds <= 4
    assert (report["passed"] >= 4) or rounds == 4
    drew = f"drew {16 * rounds} in {rounds} rounds" if rounds > 1 else "drew 16"
    assert f"{drew}, dropped {16 * rounds - report['passed']}" in result.stdout
    # the reasons overlap (a candidate can penetrate and float): the line says so where they add up to more
    overlapping = sum(report["dropped"].values()) > 16 * rounds - report["passed"]
    assert ("one can fail several" in result.stdout) == overlapping
    # everything kept is within the thresholds (unless nothing passed) and sorted best first
    if not report["fallback"]:
        assert (scores["penetration_depth"] <= 0.05).all() and (scores["body_penetration_max"] <= 0.05).all()
        assert (scores["contact_value"] <= 0.05).all()
    key = ranking_key(scores)
    assert np.all(np.diff(key) >= 0)
    assert metadata["state"]["seat_lift"] == pytest.approx(0.05)
    assert metadata["settings"]["sampler"] == "ddim" and metadata["settings"]["seed"] == 3
    assert (metadata["settings"]["temperature"], metadata["settings"]["translation_temperature"]) == (0.8, 1.0)
    # --max-penetration is the threshold both ways (object in body, body in object)
    assert metadata["settings"]["max_body_penetration"] == pytest.approx(0.05)


def _poses_at(offsets) -> torch.Tensor:
    """Joint sets (K, 22, 3): one fixed skeleton moved by each (3,) offset, so that the MPJPE
    between two of them is the distance between their offsets."""
    skeleton = torch.linspace(0, 1, 66).reshape(22, 3)
    return skeleton[None] + torch.as_tensor(offsets, dtype=torch.float32)[:, None]


def test_covering_selection_picks_medoids_not_outliers():
    # poses 1 cm apart along x, in shuffled order: the one that stands closest to all is the median
    positions = torch.randperm(11, generator=torch.Generator().manual_seed(0)).float()
    line = _poses_at(torch.stack([0.01 * positions, torch.zeros(11), torch.zeros(11)], 1))
    assert positions[covering_selection(line, 1)[0]] == 5
    assert covering_selection(line.double(), 3) == covering_selection(line, 3)  # the joints' own dtype throughout
    # a crowd of 5 at 0, 3 poses 1 m to one side, 1 pose 2 m to the other: with two picks, the
    # crowd and the three (mean distance 2/9 m) beat the crowd and the far one (3/9 m), which a
    # farthest-point choice would take
    centres = [[0, 0, 0]] * 5 + [[1, 0, 0]] * 3 + [[-2, 0, 0]]
    jitter = 0.001 * torch.arange(9.0)[:, None] * torch.tensor([0.0, 1.0, 0.0])
    chosen = covering_selection(_poses_at(torch.tensor(centres) + jitter), 2)
    assert chosen[0] < 5 and 5 <= chosen[1] < 8
    # three picks of those nine: one from each place
    assert sorted(0 if i < 5 else 1 if i < 8 else 2 for i in covering_selection(_poses_at(centres), 3)) == [0, 1, 2]
    # exact duplicates are never chosen twice; asking for more than there are returns each once
    assert sorted(covering_selection(_poses_at([[0, 0, 0]] * 4), 6)) == [0, 1, 2, 3]
    # choosing among some (those that passed the filter) to cover all (everything drawn): six
    # dropped poses at x = 1 m, two choices at 0 and one at 0.9 m. Covering all, the one at 0.9
    # (total 6 x 0.1 + 2 x 0.9 = 2.4 m against 6.9 m); covering only the choices, one at 0
    drawn = _poses_at([[1, 0, 0]] * 6 + [[0, 0, 0]] * 2 + [[0.9, 0, 0]])
    assert covering_selection(drawn, 1, choices=[6, 7, 8]) == [8]
    assert covering_selection(drawn[6:], 1) == [0]
    assert sorted(covering_selection(drawn, 5, choices=[8, 6, 7])) == [6, 7, 8]
    # covering other poses (the ground truth): candidates at x = 0, 0.5, 1 and 2 m, targets at
    # 0.9 and 1.1 m and 1.9 m: one pick, the one at 1 m (0.1 + 0.1 + 0.9 m in all, against 0.5 +
    # 0.7 + 0.2 m from 2 m); two, 1 m and 2 m; the candidates' own medoid would be 0.5 m
    candidates = _poses_at([[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [2, 0, 0]])
    targets = _poses_at([[0.9, 0, 0], [1.1, 0, 0], [1.9, 0, 0]])
    assert covering_selection(candidates, 1, targets=targets) == [2]
    assert covering_selection(candidates, 2, targets=targets) == [2, 3]
    assert covering_selection(candidates, 1, choices=[0, 1], targets=targets) == [1]
    assert covering_selection(candidates, 1) in ([1], [2])  # 0.5 and 1 m tie covering the candidates themselves


def test_weighted_covering_selection_is_the_weighted_medoid():
    # five poses at 0 counting 0.1 each, three at 1 m counting 1 each: one pick covers the weighted
    # total best from 1 m (5 x 0.1 x 1 = 0.5 m, against 3 x 1 = 3 m from 0); unweighted, from 0
    poses = _poses_at([[0, 0, 0]] * 5 + [[1, 0, 0]] * 3)
    weights = torch.tensor([0.1] * 5 + [1.0] * 3)
    assert covering_selection(poses, 1)[0] < 5
    assert covering_selection(poses, 1, weights=weights)[0] >= 5
    assert covering_selection(poses, 1, weights=torch.ones(8)) == covering_selection(poses, 1)
    # the weights are the poses to cover's: covering targets at 0 and 1 m from choices at 0.2 and
    # 0.9 m, the target at 0 counting 4 times picks 0.2 m (4 x 0.2 + 0.8 against 4 x 0.9 + 0.1)
    candidates, targets = _poses_at([[0.2, 0, 0], [0.9, 0, 0]]), _poses_at([[0, 0, 0], [1, 0, 0]])
    assert covering_selection(candidates, 1, targets=targets, weights=torch.tensor([4.0, 1.0])) == [0]
    assert covering_selection(candidates, 1, targets=targets, weights=torch.tensor([1.0, 4.0])) == [1]


def test_candidate_weights_follow_the_prior_score():
    from chairs_gen.sampling import candidate_weights

    scores = {"prior_score": np.array([0.0, 1.0, 3.0, 2000.0])}
    weights = candidate_weights(scores, 0.5)
    # only ratios matter: exp(-0.5 x the difference in score), and the far outlier stays above 0
    torch.testing.assert_close(weights[1:3] / weights[0], torch.tensor([np.exp(-0.5), np.exp(-1.5)]).float())
    assert 0 < float(weights[3]) < 1e-6
    assert candidate_weights(scores, 0.0) is None and candidate_weights({"contact": np.zeros(4)}, 0.5) is None


def test_cluster_weights_average_each_medoids_nearest_candidates():
    from chairs_gen.sampling import cluster_weights

    # poses at x = 0, 0.1, 0.2 (around the medoid at 0.1) and 1.0, 1.3 (around the medoid at 1.0)
    poses = _poses_at([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [1.0, 0, 0], [1.3, 0, 0]])
    weights = cluster_weights(poses, [3, 1])
    expected = torch.tensor([[0, 0, 0, 0.5, 0.5], [1 / 3, 1 / 3, 1 / 3, 0, 0]])
    torch.testing.assert_close(weights, expected)
    # the weighted mean of the joints is the cluster's centre: x = 1.15 and x = 0.1
    centres = torch.einsum("ck,kjd->cjd", weights, poses)
    torch.testing.assert_close(centres, _poses_at([[1.15, 0, 0], [0.1, 0, 0]]))
    # two medoids at the same pose: each keeps at least itself
    twins = cluster_weights(_poses_at([[0, 0, 0], [0, 0, 0], [1, 0, 0]]), [0, 1])
    assert twins[1, 1] > 0 and torch.allclose(twins.sum(1), torch.ones(2))


def test_cluster_centres_move_toward_each_clusters_geometric_median(open_body):
    """Three bodies at x = 0 and one at 0.3 m: their mean stands at 0.075 m, their geometric median
    (the point of least mean distance) at 0, where three of them are; a fifth body far off is the
    other cluster, which must not pull the first."""
    from chairs_gen.body.params import BodyParams
    from chairs_gen.eval.metrics import pairwise_mpjpe
    from chairs_gen.sampling import cluster_centres

    params = BodyParams.identity(5)
    params.transl[:, 0] = torch.tensor([0.0, 0.0, 0.0, 0.3, 5.0])
    with torch.no_grad():
        joints = open_body(params).joints[:, :22]
    plain = cluster_centres(params, joints, [0, 4], open_body, rounds=0)
    torch.testing.assert_close(plain.transl[:, 0], torch.tensor([0.075, 5.0]))
    centres = cluster_centres(params, joints, [0, 4], open_body)
    assert abs(float(centres.transl[0, 0])) < 0.01 and float(centres.transl[1, 0]) == pytest.approx(5.0)
    with torch.no_grad():
        moved, mean = (open_body(c).joints[:1, :22] for c in (centres, plain))
    # the cluster's mean distance to its centre, which coverage measures, is lower than to its mean
    assert pairwise_mpjpe(moved, joints[:4]).mean() < pairwise_mpjpe(mean, joints[:4]).mean() - 0.02
    # weighted: the body at 0.3 m counting more than the three at 0 together is their weighted
    # geometric median, and their weighted mean (0.1 x 3 x 0 + 1 x 0.3) / 1.3 stands at 0.23 m
    weights = torch.tensor([0.1, 0.1, 0.1, 1.0, 1.0])
    plain = cluster_centres(params, joints, [0, 4], open_body, rounds=0, weights=weights)
    torch.testing.assert_close(plain.transl[:, 0], torch.tensor([0.3 / 1.3, 5.0]))
    weighted = cluster_centres(params, joints, [0, 4], open_body, weights=weights)
    assert abs(float(weighted.transl[0, 0]) - 0.3) < 0.01


def test_centres_replace_medoids_by_cluster_means_that_pass(trained, open_body):
    from chairs_gen.data.prepared import PreparedDataset
    from chairs_gen.sampling import SampleSettings, load_checkpoint_for_sampling, sample_interactions

    data, checkpoint = trained
    model, num_points, _ = load_checkpoint_for_sampling(checkpoint)
    obj = PreparedDataset(data, "train", num_points=num_points).object("office_chair_0_002")
    state = obj.state({})
    thresholds = {"max_penetration": 0.1, "max_body_penetration": 0.1, "max_contact": 0.1}

    def draw(selection):
        settings = SampleSettings(n=4, oversample=4, max_rounds=1, seed=3, selection=selection, **thresholds)
        return sample_interactions(model, open_body, obj, state, settings, num_points=num_points)

    diverse, centres = draw("diverse"), draw("centres")
    assert centres.report["kept"] == diverse.report["kept"] == 4 and 0 <= centres.report["centred"] <= 4
    assert "centred" not in diverse.report
    # the same candidates and medoids: where no centre passed, the medoid is kept as it was; where
    # one did, the body is new (the mean of its cluster, unless the medoid was alone in it), and
    # every kept body passes
    moved = (centres.params.transl - diverse.params.transl).norm(dim=-1) > 1e-6
    assert 1 <= int(moved.sum()) <= centres.report["centred"]
    for name, limit in zip(("penetration_depth", "body_penetration_max", "contact_value"), thresholds.values()):
        assert (centres.scores[name] <= limit).all()
    unmoved = ~moved.numpy()
    np.testing.assert_allclose(centres.scores["penetration_depth"][unmoved], diverse.scores["penetration_depth"][unmoved],
                               rtol=1e-5)


def test_diverse_selection_keeps_passing_candidates_other_than_the_best(trained, tmp_path):
    data, checkpoint = trained
    args = ["sample", "--object", f"{data}:office_chair_0_002", "--checkpoint", str(checkpoint), "--n", "4",
            "--oversample", "4", "--max-penetration", "0.2", "--max-contact", "0.2", "--no-guidance", "--seed", "3",
            "--quiet"]
    for selection in ("best", "diverse", "centres"):
        result = run_cli(*args, "--selection", selection, "--out", str(tmp_path / f"{selection}.npz"))
        assert result.returncode == 0, result.stderr
    centred = load_samples(tmp_path / "centres.npz")[2]["report"]["centred"]
    assert f"kept 4 ({centred} of them cluster centres)" in result.stdout
    best, _, best_meta = load_samples(tmp_path / "best.npz")
    diverse, diverse_scores, meta = load_samples(tmp_path / "diverse.npz")
    assert meta["settings"]["selection"] == "diverse" and meta["report"]["kept"] == diverse.batch_size == 4
    assert meta["report"]["passed"] == best_meta["report"]["passed"] > 4  # the same candidates, more than kept
    assert (diverse_scores["penetration_depth"] <= 0.2).all() and (diverse_scores["contact_value"] <= 0.2).all()
    assert not np.array_equal(np.sort(diverse.transl[:, 0].numpy()), np.sort(best.transl[:, 0].numpy()))
    bad = run_cli(*args, "--selection", "random", "--out", str(tmp_path / "never.npz"))
    assert bad.returncode == 2 and "invalid choice: 'random'" in bad.stderr and not (tmp_path / "never.npz").exists()


def test_impossible_thresholds_keep_the_best_and_say_so(trained, tmp_path):
    data, checkpoint = trained
    out = tmp_path / "s.npz"
    result = run_cli("sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint), "--n", "2",
                     "--oversample", "3", "--max-penetration", "0", "--max-contact", "0", "--no-guidance", "--out",
                     str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    assert "no candidate passed the filter; kept the best 2" in result.stderr
    params, scores, metadata = load_samples(out)
    assert params.batch_size == 2 and metadata["report"]["fallback"]
    assert metadata["report"]["rounds"] == 4  # nothing ever passed: every round the default allows was drawn
    assert np.all(np.diff(ranking_key(scores)) >= 0)
    bad = run_cli("sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint), "--n", "0")
    assert bad.returncode == 2 and "must be positive" in bad.stderr
    bad = run_cli("sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint), "--max-rounds", "0")
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "--max-rounds: must be positive, got 0" in bad.stderr
    bad = run_cli("sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint),
                  "--guidance-min-alpha-cumprod", "1.5", "--out", str(tmp_path / "never.npz"))
    assert bad.returncode == 2 and "--guidance-min-alpha-cumprod must lie in [0, 1], got 1.5" in bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "never.npz").exists()


def test_sample_without_filter_keeps_every_draw_and_is_deterministic(trained, tmp_path):
    data, checkpoint = trained
    args = ["sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint), "--n", "3",
            "--no-filter", "--no-guidance", "--sampler", "ddpm", "--quiet"]
    first = run_cli(*args, "--out", str(tmp_path / "a.npz"))
    assert first.returncode == 0 and "no effect" not in first.stderr
    # the filter's own options change nothing without it, and the command says so
    unused = run_cli(*args, "--oversample", "3", "--repair", "--out", str(tmp_path / "b.npz"))
    assert unused.returncode == 0 and "--oversample, --repair have no effect with --no-filter" in unused.stderr
    a, scores_a, meta = load_samples(tmp_path / "a.npz")
    b, _, _ = load_samples(tmp_path / "b.npz")
    assert a.batch_size == 3 and meta["report"]["drawn"] == 3
    np.testing.assert_array_equal(a.transl.numpy(), b.transl.numpy())


def test_guidance_restricted_to_steps_no_schedule_reaches_changes_nothing(trained, tmp_path):
    # every alphas_cumprod is < 1, so with the threshold at 1 guidance never acts: the unguided draw
    data, checkpoint = trained
    args = ["sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint), "--n", "3", "--no-filter", "--quiet"]
    for name, extra in [("plain", []), ("never", ["--guidance", "--guidance-min-alpha-cumprod", "1"]),
                        ("guided", ["--guidance"])]:
        assert run_cli(*args, *extra, "--out", str(tmp_path / f"{name}.npz")).returncode == 0
    plain, never, guided = (load_samples(tmp_path / f"{name}.npz")[0] for name in ("plain", "never", "guided"))
    np.testing.assert_array_equal(never.transl.numpy(), plain.transl.numpy())
    assert not np.array_equal(guided.transl.numpy(), plain.transl.numpy())


def test_the_filter_draws_more_rounds_while_too_few_pass(trained, open_body):
    from chairs_gen.data.prepared import PreparedDataset
    from chairs_gen.sampling import SampleSettings, load_checkpoint_for_sampling, round_seed, sample_interactions

    data, checkpoint = trained
    model, num_points, _ = load_checkpoint_for_sampling(checkpoint)
    obj = PreparedDataset(data, "train", num_points=num_points).object("stool_0_005")
    state = obj.state({})

    def draw(**options):
        settings = SampleSettings(guidance=False, seed=11, max_body_penetration=1.0, max_contact=1.0, **options)
        return sample_interactions(model, open_body, obj, state, settings, num_points=num_points)

    # unfiltered, 8 drawn: the filter's first round of 4 x 2 (the same batch and seed)
    depth = np.sort(draw(n=8, filter=False).scores["penetration_depth"])
    threshold = float(depth[1] + depth[2]) / 2  # exactly 2 of the first round's 8 pass
    one = draw(n=4, oversample=2, max_penetration=threshold, max_rounds=1)
    assert (one.report["rounds"], one.report["drawn"], one.report["passed"], one.report["kept"]) == (1, 8, 2, 2)
    more = draw(n=4, oversample=2, max_penetration=threshold, max_rounds=6)
    rounds, passed = more.report["rounds"], more.report["passed"]
    assert rounds >= 2 and more.report["drawn"] == 8 * rounds and (passed >= 4 or rounds == 6)
    assert more.report["kept"] == min(4, passed) and (more.scores["penetration_depth"] <= threshold).all()
    # round 0 is the single round's draw: its two passing candidates are among the kept (the best ranked)
    kept = {round(float(v), 6) for v in more.scores["penetration_depth"]}
    assert {round(float(v), 6) for v in one.scores["penetration_depth"]} <= kept or passed > 4
    # when the first round is enough, it is the only one; the rounds' seeds are distinct
    assert draw(n=4, oversample=2, max_penetration=1.0).report["rounds"] == 1
    assert round_seed(11, 0) == 11 and len({round_seed(11, k) for k in range(6)}) == 6


def test_candidates_are_split_over_point_samples_of_the_object(trained, open_body):
    from chairs_gen.data.prepared import PreparedDataset
    from chairs_gen.sampling import condition_batches, load_checkpoint_for_sampling, sample_interactions

    data, checkpoint = trained
    model, num_points, _ = load_checkpoint_for_sampling(checkpoint)
    obj = PreparedDataset(data, "train", num_points=num_points).object("stool_0_005")
    state = obj.state({})
    batches = condition_batches(obj, state, num_points, 10, 0, point_samples=3)
    assert [len(b["joint_values"]) for b in batches] == [4, 3, 3]
    assert len(condition_batches(obj, state, num_points, 2, 0, point_samples=3)) == 2  # none left empty
    # each batch reads its own sample of the same surface: other points, each on one of its parts
    first, second = batches[0]["points"], batches[1]["points"]
    assert not torch.allclose(first, second)
    assert obj.part_sdf(second, state[None]).abs().min(-1).values.max() < 3e-3

    def draw(point_samples: int, n: int):
        settings = SampleSettings(n=n, filter=False, guidance=False, seed=5, point_samples=point_samples)
        return sample_interactions(model, open_body, obj, state, settings, num_points=num_points).params.transl

    # the first point sample draws from the seed itself, as one point sample always did (the kept
    # order is the selection's); the second reads other points and another seed
    one, two = draw(1, 3), draw(2, 6)
    nearest = torch.cdist(one, two).min(-1)
    assert nearest.values.max() < 1e-6
    assert len(set(nearest.indices.tolist())) == 3


def test_repair_moves_penetrating_candidates_out_and_keeps_those_that_then_pass(trained, open_body):
    from chairs_gen.data.prepared import PreparedDataset
    from chairs_gen.sampling import (Candidates, SampleSettings, drop_reasons, load_checkpoint_for_sampling,
                                     repair_candidates, sample_interactions, score_samples)

    data, checkpoint = trained
    model, num_points, _ = load_checkpoint_for_sampling(checkpoint)
    obj = PreparedDataset(data, "train", num_points=num_points).object("office_chair_0_002")
    state = obj.state({})

    def draw(**options):
        settings = SampleSettings(**{"n": 4, "oversample": 4, "max_rounds": 1, "seed": 5, "max_contact": 1.0,
                                     **options})
        return sample_interactions(model, open_body, obj, state, settings, num_points=num_points)

    # the filter's round of 4 x 4 is these 16 draws (the same batch and seed); thresholds that half
    # of them fail on penetration
    plain = draw(filter=False, n=16)
    limit = float(np.median(np.maximum(plain.scores["penetration_depth"], plain.scores["body_penetration_max"])))
    thresholds = {"max_penetration": limit, "max_body_penetration": limit}
    without, repaired = draw(**thresholds), draw(repair=True, **thresholds)
    assert "repaired" not in without.report and repaired.report["repaired"] >= 1
    # the same 16 draws: the moved ones join those that passed as they were
    assert repaired.report["passed"] == without.report["passed"] + repaired.report["repaired"]
    for name, value in (("penetration_depth", limit), ("body_penetration_max", limit)):
        assert (repaired.scores[name] <= value).all()

    # on the candidates themselves: only rows dropped for penetration move (no contact threshold to
    # fail here), each moved row passes and carries its own body's joints and scores; the labels stay
    settings = SampleSettings(max_contact=1.0, **thresholds)
    params = plain.params
    with torch.no_grad():
        bodies = open_body(params)
    scores = score_samples(open_body, params, obj, state, body_output=bodies)
    labels = torch.arange(16)
    out, count = repair_candidates(Candidates(params, labels, bodies.joints, scores), open_body, obj, state, settings)
    reasons = drop_reasons(scores, settings)
    penetrating = reasons["penetration_depth"] | reasons["body_penetration"]
    moved = ((out.params.transl - params.transl).norm(dim=-1) > 1e-7).numpy() | \
        ((out.params.body_pose - params.body_pose).abs().amax((1, 2, 3)) > 1e-7).numpy()
    assert count == int(moved.sum()) >= 1 and not (moved & ~penetrating).any()
    assert torch.equal(out.interaction_index, labels)
    with torch.no_grad():
        moved_joints = open_body(out.params[torch.as_tensor(moved)]).joints
    torch.testing.assert_close(out.joints[torch.as_tensor(moved)], moved_joints)
    assert not drop_reasons({k: v[moved] for k, v in out.scores.items()}, settings)["penetration_depth"].any()
    assert (out.scores["penetration_depth"][moved] < scores["penetration_depth"][moved]).all()


def test_repair_moves_candidates_that_only_float_back_onto_the_object(open_body, ottoman):
    """On a flat 45 cm block: a body seated on it passes; the same body 6 cm above it fails the
    filter for contact alone, and `repair_candidates` brings it straight down (the top's normal is
    +z) until its nearest vertex is 5 mm from the top: the same pose, and it passes. The body 25 cm
    above, beyond `REPAIR_REACH`, stays where it is."""
    from chairs_gen.sampling import (REPAIR_REACH, Candidates, SampleSettings, drop_reasons, repair_candidates,
                                     score_samples)

    params = sitting_params(open_body, ottoman).map(lambda t: t.expand(3, *t.shape[1:]).clone())
    params.transl[1:, 2] += torch.tensor([0.06, 0.25])
    state = ottoman.default_state
    with torch.no_grad():
        bodies = open_body(params)
    scores = score_samples(open_body, params, ottoman, state, body_output=bodies)
    settings = SampleSettings(max_penetration=0.02, max_body_penetration=0.02, max_contact=0.02)
    reasons = drop_reasons(scores, settings)
    assert not any(r[0] for r in reasons.values())
    assert reasons["no_contact"][1:].all() and not reasons["penetration_depth"][1:].any()
    assert not reasons["body_penetration"][1:].any() and scores["contact_value"][2] > REPAIR_REACH

    out, count = repair_candidates(Candidates(params, torch.zeros(3, dtype=torch.long), bodies.joints, scores),
                                   open_body, ottoman, state, settings)
    assert count == 1
    for row in (0, 2):
        assert torch.equal(out.params.transl[row], params.transl[row]) and torch.equal(out.joints[row], bodies.joints[row])
        assert out.scores["contact_value"][row] == scores["contact_value"][row]
    drop = params.transl[1] - out.params.transl[1]
    torch.testing.assert_close(drop[:2], torch.zeros(2), atol=1e-4, rtol=0)
    torch.testing.assert_close(drop[2], torch.tensor(float(scores["contact_value"][1]) - 0.005), atol=1e-4, rtol=0)
    for name in ("global_orient", "body_pose", "betas"):
        assert torch.equal(getattr(out.params, name), getattr(params, name))
    assert abs(float(out.scores["contact_value"][1]) - 0.005) < 1.5e-3
    assert not any(r[1] for r in drop_reasons(out.scores, settings).values())
    with torch.no_grad():
        torch.testing.assert_close(out.joints[1], open_body(out.params[torch.as_tensor([1])]).joints[0])


def test_an_open_label_is_drawn_from_the_head_and_none_drops_it(trained, open_body):
    from chairs_gen.data.prepared import PreparedDataset
    from chairs_gen.sampling import SampleSettings, load_checkpoint_for_sampling, sample_interactions

    data, checkpoint = trained
    model, num_points, _ = load_checkpoint_for_sampling(checkpoint)
    obj = PreparedDataset(data, "train", num_points=num_points).object("stool_0_005")
    state = obj.state({})
    settings = dict(n=4, guidance=False, filter=False, seed=5)

    def draw(interaction):
        samples = sample_interactions(model, open_body, obj, state, SampleSettings(interaction=interaction, **settings),
                                      num_points=num_points)
        return samples.params.transl, samples.report["interactions"]

    # a head certain of "lean_back": the open draw is the draw asked for lean_back, bit for bit
    last = model.interaction_head.mlp[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([20.0, -20.0]))  # labels 1.. = lean_back, sit_upright
    open_transl, open_labels = draw(None)
    asked_transl, asked_labels = draw("lean_back")
    assert open_labels == asked_labels == ["lean_back"] * 4
    torch.testing.assert_close(open_transl, asked_transl, rtol=0, atol=0)
    # "none" drops the label: the same as a model without a head leaving it open
    none_transl, none_labels = draw("none")
    assert none_labels == ["none"] * 4 and not torch.equal(none_transl, open_transl)
    model.interaction_head = None
    headless_transl, headless_labels = draw(None)
    assert headless_labels == ["none"] * 4
    torch.testing.assert_close(headless_transl, none_transl, rtol=0, atol=0)


def test_the_cli_reports_and_saves_each_samples_interaction(trained, tmp_path):
    data, checkpoint = trained
    args = ["sample", "--object", f"{data}:stool_0_005", "--checkpoint", str(checkpoint), "--n", "6", "--no-filter",
            "--no-guidance"]
    result = run_cli(*args, "--out", str(tmp_path / "open.npz"), "--rrd", str(tmp_path / "open.rrd"))
    assert result.returncode == 0, result.stderr
    _, _, metadata = load_samples(tmp_path / "open.npz")
    labels = metadata["report"]["interactions"]
    assert len(labels) == 6 and set(labels) <= {"lean_back", "sit_upright"}
    line = next(s for s in result.stdout.splitlines() if s.startswith("kept interactions: "))
    assert sum(int(part.split()[-1]) for part in line.removeprefix("kept interactions: ").split(", ")) == 6
    none = run_cli(*args, "--interaction", "none", "--out", str(tmp_path / "none.npz"), "--quiet")
    assert none.returncode == 0, none.stderr
    assert load_samples(tmp_path / "none.npz")[2]["report"]["interactions"] == ["none"] * 6
    assert "kept interactions" not in none.stdout


def test_score_table_rows_carry_each_samples_label_and_scores():
    from chairs_gen.viz.samples import score_table

    scores = {"penetration_depth": np.array([0.01, 0.25]), "contact_value": np.array([0.0, 0.125])}
    rows = [line.strip("|").split("|") for line in score_table(scores, ["sit_upright", "stand_beside"]).splitlines()]
    assert [c.strip() for c in rows[0]] == ["sample", "interaction", "penetration_depth", "contact_value"]
    assert [c.strip() for c in rows[3]] == ["1", "stand_beside", "0.2500", "0.1250"]
    assert [c.strip() for c in score_table(scores).splitlines()[0].strip("|").split("|")] == [
        "sample", "penetration_depth", "contact_value"]


def test_sample_bad_input_is_one_line(trained, tmp_path):
    data, checkpoint = trained
    cases = [
        (["--interaction", "juggle"], "unknown interaction 'juggle'"),
        (["--state", "no_such_joint=1"], "no_such_joint"),
        (["--checkpoint", str(tmp_path)], "not a checkpoint"),
        (["--point-samples", "0"], "argument --point-samples: must be positive, got 0"),
    ]
    for extra, message in cases:
        args = ["sample", "--object", f"{data}:office_chair_0_002", "--out", str(tmp_path / "x.npz")]
        if "--checkpoint" not in extra:
            args += ["--checkpoint", str(checkpoint)]
        result = run_cli(*args, *extra)
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.npz").exists()


def test_view_recording_opens_in_the_viewer_and_shows_the_scene(trained, tmp_path):
    data, checkpoint = trained
    samples = tmp_path / "s.npz"
    assert run_cli("sample", "--object", f"{data}:dining_chair_0_000", "--checkpoint", str(checkpoint), "--n", "2",
                   "--no-filter", "--out", str(samples), "--quiet").returncode == 0
    rrd, shot = tmp_path / "view.rrd", tmp_path / "shot.png"
    # the real viewer, headless: `--screenshot` renders the recording (shooting again where it shot
    # before the scene was drawn)
    result = run_cli("view", str(samples), "--rrd", str(rrd), "--screenshot", str(shot))
    if result.returncode == 2 and "cannot render here" in result.stderr:
        pytest.skip(f"the viewer cannot render here (needs libvulkan1 + mesa-vulkan-drivers): {result.stderr[-300:]}")
    assert result.returncode == 0, result.stderr
    assert f"rerun {rrd}" in result.stdout and f"wrote {shot}" in result.stdout
    assert_verified(rrd)
    from PIL import Image

    seat, body_colors = (233, 196, 106), [(90, 200, 120), (240, 180, 60), (220, 80, 70)]
    pixels = np.asarray(Image.open(shot).convert("RGB")).reshape(-1, 3).astype(int)

    def share(color, tolerance=40):
        return float((np.abs(pixels - np.array(color)).max(1) < tolerance).mean())

    assert share(seat) > 0.001  # the seat, in its category colour
    assert max(share(c) for c in body_colors) > 0.005  # bodies, in a plausibility colour
    no_rrd = run_cli("sample", "--object", f"{data}:dining_chair_0_000", "--screenshot", str(tmp_path / "x.png"))
    assert no_rrd.returncode == 2 and "give --rrd too" in no_rrd.stderr


def test_colourful_share_tells_a_drawn_scene_from_the_viewers_greys():
    from chairs_gen.viz.recording import COLOURFUL_SHARE, colourful_share

    greys = np.tile(np.linspace(20, 230, 100, dtype=np.uint8)[:, None, None], (1, 100, 3))
    assert colourful_share(greys) == 0.0
    drawn = greys.copy()
    drawn[40:60, 40:60] = (233, 196, 106)  # a seat, 4 % of the view
    assert colourful_share(drawn) == pytest.approx(0.04) and colourful_share(drawn) > COLOURFUL_SHARE


def test_metrics_against_known_sets():
    import torch

    from chairs_gen.eval.metrics import apd, coverage, precision

    base = torch.randn(22, 3)
    shifted = torch.stack([base, base + torch.tensor([0.3, 0.0, 0.0])])  # two poses 0.3 m apart, every joint
    assert apd(shifted) == pytest.approx(0.3, abs=1e-6)
    assert apd(shifted[:1]) == 0.0
    truth = torch.stack([base, base + torch.tensor([0.0, 1.0, 0.0])])
    # samples: both at `base`; ground truth: base and 1 m away
    samples = torch.stack([base, base])
    assert precision(samples, truth) == pytest.approx(0.0, abs=1e-6)  # every sample is on a real pose
    assert coverage(samples, truth) == pytest.approx(0.5, abs=1e-6)  # half the real poses are 1 m from any sample


def test_the_datas_own_coverage_and_means_over_objects():
    import torch

    from chairs_gen.eval.metrics import data_coverage, weighted_mean

    base = torch.randn(22, 3)
    # two real poses 1 m apart: whichever one is drawn, it covers the other at 1 m
    pair = torch.stack([base, base + torch.tensor([0.0, 1.0, 0.0])])
    assert data_coverage(pair, 1) == pytest.approx(1.0, abs=1e-6)
    # a line of poses 1 m apart: drawing all but one leaves one pose, 1 m from a drawn neighbour
    line = torch.stack([base + torch.tensor([float(i), 0.0, 0.0]) for i in range(5)])
    assert data_coverage(line, 4) == pytest.approx(1.0, abs=1e-6)
    # fewer poses drawn leave more uncovered: expected 2 m for one pose (the mean of 2.5, 1.75, 1.5, 1.75, 2.5), 1.37 m for two
    assert data_coverage(line, 1, draws=400) == pytest.approx(2.0, abs=0.1)
    assert data_coverage(line, 2, draws=400) == pytest.approx(1.367, abs=0.1)
    with pytest.raises(ValueError):
        data_coverage(line, 5)
    # a metric one object lacks is averaged over the objects that have it, weighted by samples
    rows = [{"samples": 2, "apd_m": 1.0, "data_coverage_m": 0.5}, {"samples": 6, "apd_m": 3.0}]
    assert weighted_mean(rows) == {"samples": 8, "apd_m": 2.5, "data_coverage_m": 0.5}


def test_evaluation_draws_each_distinct_state_once():
    from chairs_gen.eval.evaluate import distinct_states

    rigid = torch.zeros(5, 0)  # no joints: every row is the one state
    assert distinct_states(rigid, np.array([3, 1, 4, 0])) == [0]
    states = torch.tensor([[0.1, 0.0], [0.2, 0.0], [0.1, 0.0], [0.1, 1e-6]])
    assert distinct_states(states, np.array([2, 0, 1, 3])) == [0, 2, 3]  # row 0 repeats row 2
    assert distinct_states(states, np.array([1, 3])) == [0, 1]


def test_evaluation_splits_n_over_the_distinct_states():
    from chairs_gen.eval.evaluate import object_draws

    rigid = object_draws("stool", torch.zeros(50, 0), 32, seed=0)
    assert len(rigid) == 1 and rigid[0][1] == 32  # a rigid object: all 32 in one draw
    states = torch.rand(50, 2, generator=torch.Generator().manual_seed(0))
    draws = object_draws("recliner", states, 10, seed=0)
    assert sorted(count for _, count, _ in draws) == [2, 2, 3, 3]  # 10 over 4 states, as even as it goes
    assert len({row for row, _, _ in draws}) == 4 and all(0 <= row < 50 for row, _, _ in draws)
    assert object_draws("recliner", states, 10, seed=0) == draws  # by name and seed
    assert object_draws("recliner", states, 10, seed=1) != draws
    assert object_draws("armchair", states, 10, seed=0) != draws
    assert [count for _, count, _ in object_draws("recliner", states, 3, seed=0)] == [1, 1, 1]  # fewer than states


def test_evaluate_compare_and_data_view(trained, tmp_path):
    data, checkpoint = trained
    out = tmp_path / "eval.json"
    result = run_cli("evaluate", "--checkpoint", str(checkpoint), "--data", str(data), "--n", "2",
                     "--variant", "plain", "filtered", "--selection", "diverse", "--oversample", "4", "--json", str(out),
                     "--quiet")
    assert result.returncode == 0 and "no effect" not in result.stderr, result.stderr
    # no filtered variant: the filter's options change nothing, and the command says so
    unused = run_cli("evaluate", "--checkpoint", str(checkpoint), "--data", str(data), "--n", "1",
                     "--variant", "plain", "--oversample", "4", "--quiet")
    assert unused.returncode == 0 and "--oversample has no effect without a filtered --variant" in unused.stderr
    report = __import__("json").loads(out.read_text())
    assert report["filter_options"] == {"selection": "diverse", "oversample": 4.0, "max_rounds": 4,
                                        "prior_weight": SampleSettings().prior_weight, "repair": False}
    plain = report["variants"]["plain"]
    assert plain["overall"]["samples"] == 2 * len(report["objects"])  # no filter: every draw counts
    assert 0.0 <= plain["overall"]["plausible_rate"] <= 1.0
    for object_id, row in plain["objects"].items():
        scores = plain["scores"][object_id]
        assert row["penetration_depth_mm"] == pytest.approx(1000 * np.mean(scores["penetration_depth"]), rel=1e-6)
    assert report["articulated_objects"] == [] and "articulated" not in plain  # the test split: one armchair
    # the smoke recipe names none
    assert report["sampling"] == {"steps": 20, "guidance_min_alpha_cumprod": 0.0, "temperature": 1.0,
                                  "translation_temperature": None}
    assert report["sampling_options"] == {}  # no --temperature: the model's own
    assert report["sampled_at"] == {"steps": 20, "guidance_min_alpha_cumprod": 0.0, "temperature": 1.0,
                                    "translation_temperature": 1.0}
    assert report["interaction_head"] is True  # the smoke recipe has one: open labels are drawn from it
    compare_dir = tmp_path / "report"
    prior = ROOT / "chairs_gen" / "assets" / "models" / "prior"
    result = run_cli("compare", "--run", f"a={checkpoint}", f"b={checkpoint}", "--data", str(data), "--n", "2",
                     "--split", "train", "--variant", "plain", "filtered", "--prior", str(prior), "--selection",
                     "diverse", "--oversample", "3", "--steps", "10", "--temperature", "0.8",
                     "--translation-temperature", "1", "--out", str(compare_dir), "--quiet")
    assert result.returncode == 0, result.stderr
    text = (compare_dir / "report.md").read_text()
    assert "| a |" in text and "| b |" in text and "**" in text
    # the report names the prior and the filter's options every run was evaluated with
    assert f"interaction prior (its score for every run; the filter ranks by it): `{prior}`" in text
    assert "ranked with the prior's score; selection diverse, oversample 3.0" in text
    assert "sampling, every run: steps 10, temperature 0.8, translation_temperature 1.0" in text
    assert (f"- **a**: `{checkpoint}`, sampled at steps 10, guidance_min_alpha_cumprod 0.0, temperature 0.8, "
            "translation_temperature 1.0") in text
    # the train split holds an office chair and a stool (articulated) and a dining chair (rigid):
    # their own table is the sample-weighted mean of the articulated objects' rows
    runs = __import__("json").loads((compare_dir / "results.json").read_text())
    a = runs["a"]
    assert a["articulated_objects"] == ["office_chair_0_002", "stool_0_005"]
    rows = [a["variants"]["plain"]["objects"][o] for o in a["articulated_objects"]]
    expected = sum(r["penetration_depth_mm"] * r["samples"] for r in rows) / sum(r["samples"] for r in rows)
    assert a["variants"]["plain"]["articulated"]["penetration_depth_mm"] == pytest.approx(expected)
    assert a["variants"]["plain"]["articulated"]["samples"] == 4
    assert a["filter_options"] == {"selection": "diverse", "oversample": 3.0, "max_rounds": 4,
                                   "prior_weight": SampleSettings().prior_weight, "repair": False}
    assert a["sampling_options"] == {"steps": 10, "temperature": 0.8, "translation_temperature": 1.0}
    filtered = a["variants"]["filtered"]
    # the prior scored what the filter kept: its score is a column, the mean of the kept samples' scores
    for object_id, row in filtered["objects"].items():
        if row["samples"]:
            assert row["prior_score"] == pytest.approx(np.mean(filtered["scores"][object_id]["prior_score"]), rel=1e-5)
    assert "prior_score" in text
    assert "Articulated objects only (office_chair_0_002, stool_0_005):" in text
    assert (compare_dir / "metrics_plain.png").stat().st_size > 1000
    assert_verified(compare_dir / "samples.rrd")
    rrd = tmp_path / "data.rrd"
    result = run_cli("data", "view", str(data), "--split", "train", "--n", "3", "--rrd", str(rrd))
    assert result.returncode == 0 and rrd.stat().st_size > 10_000, result.stderr
    assert_verified(rrd)
    # each ground-truth interaction's program is in the score table and on its body
    printed = rerun_rrd("print", rrd, "-vv").stdout
    assert " - /score_table -" in printed and "component: interaction" in printed
    bad = run_cli("data", "view", str(data), "--object", "nope", "--rrd", str(rrd))
    assert bad.returncode == 2 and "no object 'nope'" in bad.stderr


def test_a_centre_floating_off_the_seat_is_moved_back_to_it(open_body, ottoman):
    from conftest import sitting_params

    from chairs_gen.eval.metrics import BODY_JOINTS
    from chairs_gen.sampling import centre_bodies, drop_reasons, score_samples

    # three candidates sitting 4 cm above the seat, their cluster's centre with them: it fails the
    # 2 cm contact threshold only, and is brought down to touch (a rigid move) rather than dropped
    base = sitting_params(open_body, ottoman)
    params = base.map(lambda t: t.expand(3, *t.shape[1:]).clone())
    params.transl[:, 2] += 0.04
    state = ottoman.default_state
    settings = SampleSettings()
    with torch.no_grad():
        joints = open_body(params).joints[:, :BODY_JOINTS]
    scores = score_samples(open_body, params, ottoman, state)
    assert drop_reasons(scores, settings)["no_contact"].all()
    chosen, chosen_scores, centred = centre_bodies(params, scores, joints, [0], open_body, ottoman, state, settings)
    assert centred.tolist() == [True]
    assert float(chosen_scores["contact_value"][0]) < 0.01 and float(chosen_scores["body_penetration_max"][0]) < 0.005
    assert 0.02 < float(params.transl[0, 2] - chosen.transl[0, 2]) < 0.045  # down, by about the gap it had
    rescored = score_samples(open_body, chosen, ottoman, state)
    for name, value in rescored.items():  # the scores returned are the kept body's own
        np.testing.assert_allclose(chosen_scores[name], value, atol=1e-6)


def test_view_reads_the_object_as_the_samples_were_drawn(trained, tmp_path):
    """A Y-up stool in millimetres, sampled with --up-axis y --scale 0.001: `view` reloads it with
    those options (recorded in the samples file); an option given to `view` overrides them."""
    _, checkpoint = trained
    stool = trimesh.creation.cylinder(radius=250.0, height=450.0, sections=32)
    stool.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # its axis along +Y
    stool.apply_translation([0.0, 225.0, 0.0])
    stool.export(tmp_path / "stool.obj")
    samples = tmp_path / "s.npz"
    result = run_cli("sample", "--object", str(tmp_path / "stool.obj"), "--up-axis", "y", "--scale", "0.001",
                     "--checkpoint", str(checkpoint), "--n", "2", "--no-filter", "--out", str(samples), "--quiet")
    assert result.returncode == 0, result.stderr
    loading = load_samples(samples)[2]["object_loading"]
    assert loading == {"up_axis": "y", "front_axis": None, "scale": 0.001, "part_labels": True}
    viewed = run_cli("view", str(samples), "--rrd", str(tmp_path / "v.rrd"))
    assert viewed.returncode == 0, viewed.stderr
    overridden = run_cli("view", str(samples), "--rrd", str(tmp_path / "w.rrd"), "--scale", "1")
    assert overridden.returncode == 2 and "looks like millimetres" in overridden.stderr
    assert not (tmp_path / "w.rrd").exists()
    arrays = dict(np.load(samples))
    metadata = json.loads(str(arrays["metadata"]))
    metadata["object_loading"]["scale"] = -1
    np.savez(tmp_path / "bad.npz", **{**arrays, "metadata": np.array(json.dumps(metadata))})
    bad = run_cli("view", str(tmp_path / "bad.npz"), "--rrd", str(tmp_path / "w.rrd"))
    assert bad.returncode == 2 and "object_loading metadata is not valid" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_a_checkpoint_without_its_recipe_is_a_one_line_error(trained, tmp_path):
    import json
    import shutil

    data, checkpoint = trained
    broken = tmp_path / "broken"
    shutil.copytree(checkpoint, broken)
    config = json.loads((broken / "config.json").read_text())
    del config["recipe"]
    (broken / "config.json").write_text(json.dumps(config))
    result = run_cli("sample", "--object", f"{data}:office_chair_0_002", "--checkpoint", str(broken),
                     "--out", str(tmp_path / "x.npz"))
    assert result.returncode == 2 and "names no recipe.data.num_points" in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.npz").exists()


def test_prior_choice_for_sample(trained, tmp_path):
    """--no-filter with a --prior still scores every sample with it; --no-prior filters without one."""
    data, checkpoint = trained
    prior = ROOT / "chairs_gen" / "assets" / "models" / "prior"
    common = ["sample", "--object", f"{data}:office_chair_0_002", "--checkpoint", str(checkpoint), "--n", "2",
              "--quiet"]
    scored = run_cli(*common, "--no-filter", "--prior", str(prior), "--out", str(tmp_path / "a.npz"))
    assert scored.returncode == 0, scored.stderr
    _, scores, metadata = load_samples(tmp_path / "a.npz")
    assert metadata["prior"] == str(prior) and scores["prior_score"].shape == (2,)
    from chairs_gen.data.prepared import PreparedDataset

    # the map from the object's file (its root link) into the bodies' frame, at the sampled state
    chair = PreparedDataset(data, "train", num_points=64).object("office_chair_0_002")
    np.testing.assert_allclose(metadata["canonical_from_source"], chair.canonical_from_source(), atol=1e-6)
    assert np.all(np.isfinite(scores["prior_score"])) and np.all(scores["prior_score"] >= 0)
    unscored = run_cli(*common, "--oversample", "2", "--no-prior", "--out", str(tmp_path / "b.npz"))
    assert unscored.returncode == 0, unscored.stderr
    _, scores, metadata = load_samples(tmp_path / "b.npz")
    assert metadata["prior"] is None and "prior_score" not in scores
    both = run_cli(*common, "--prior", str(prior), "--no-prior")
    assert both.returncode == 2 and "not allowed with argument" in both.stderr


def test_the_shipped_prior_is_left_out_for_another_body():
    from chairs_gen.errors import ChairsGenWarning
    from chairs_gen.sampling import default_model_dir, shipped_prior_for

    assert shipped_prior_for("open") == default_model_dir("prior")
    with pytest.warns(ChairsGenWarning, match="scores the open body, not smplx-neutral"):
        assert shipped_prior_for("smplx-neutral") is None


def test_evaluate_counts_the_draws_where_nothing_passed(trained):
    """Impossible thresholds: every draw falls back to its best-ranked samples, which count (as a
    user of `sample` gets them), and the result says in how many draws of which objects."""
    from chairs_gen.eval.evaluate import evaluate

    data, checkpoint = trained
    result = evaluate(checkpoint, data, n=2, variants=["filtered"], states_per_object=1,
                      filter_options={"max_penetration": 0.0, "max_body_penetration": 0.0, "max_contact": 0.0,
                                      "oversample": 2, "max_rounds": 1, "selection": "best"})
    filtered = result["variants"]["filtered"]
    assert filtered["overall"]["samples"] == 2 * len(result["objects"])
    touching = [o for o, scores in filtered["scores"].items()
                if np.any((np.asarray(scores["penetration_depth"]) == 0) & (np.asarray(scores["contact_value"]) == 0))]
    assert sorted(filtered["fallback_draws"]) == sorted(set(result["objects"]) - set(touching))
    assert all(count == 1 for count in filtered["fallback_draws"].values())


def test_summary_table_marks_the_best_and_apd_nearest_the_data():
    from chairs_gen.eval.evaluate import summary_table

    runs = {"wild": {"samples": 4, "apd_m": 0.9, "data_apd_m": 0.4, "coverage_m": 0.10, "data_coverage_m": 0.14},
            "close": {"samples": 4, "apd_m": 0.38, "data_apd_m": 0.4, "coverage_m": 0.12, "data_coverage_m": 0.14}}
    lines = summary_table(runs, "run", mark_best=True).splitlines()
    assert lines[0] == "| run | samples | apd_m | data_apd_m | coverage_m | data_coverage_m |"
    assert lines[2] == "| wild | 4 | 0.9 | 0.4 | **0.1** | 0.14 |"  # lower coverage is better
    assert lines[3] == "| close | 4 | **0.38** | 0.4 | 0.12 | 0.14 |"  # the spread nearest the data's
    plain = summary_table({"a": {"samples": 1, "plausible_rate": 0.5}, "b": {"samples": 2}}, "object")
    assert "**" not in plain and plain.splitlines()[3] == "| b | 2 | - |"


def test_compare_refuses_a_run_name_twice_and_a_bad_run_before_evaluating(trained, tmp_path, monkeypatch, capsys):
    from chairs_gen import cli
    from chairs_gen.eval import evaluate as evaluation

    data, checkpoint = trained
    twice = run_cli("compare", "--run", f"a={checkpoint}", f"a={checkpoint}", "--data", str(data),
                    "--out", str(tmp_path / "r1"))
    assert twice.returncode == 2 and "the name 'a' is given twice" in twice.stderr

    def evaluated(*args, **kwargs):
        raise AssertionError("run a was evaluated before run b's checkpoint was read")

    monkeypatch.setattr(evaluation, "evaluate", evaluated)
    assert cli.main(["compare", "--run", f"a={checkpoint}", f"b={tmp_path}", "--data", str(data), "--no-prior",
                     "--out", str(tmp_path / "r2"), "--quiet"]) == 2
    assert "not a checkpoint" in capsys.readouterr().err
    monkeypatch.undo()
    none = run_cli("compare", "--run", f"a={checkpoint}", "--data", str(data), "--variant", "--out",
                   str(tmp_path / "r3"))
    assert none.returncode == 2 and "no variant to evaluate" in none.stderr
    assert not any((tmp_path / name).exists() for name in ("r1", "r2", "r3"))


def test_recording_holds_the_point_cloud_hidden_until_toggled(open_body, ottoman, tmp_path):
    """The object's surface points at each cell, coloured by category: logged under one entity that
    the blueprint hides (the viewer's eye icon shows it; hiding a parent hides its children)."""
    from chairs_gen.viz.samples import POINT_CLOUD, write_samples_recording

    params = sitting_params(open_body, ottoman, batch=3)
    rrd = tmp_path / "s.rrd"
    write_samples_recording(rrd, ottoman, ottoman.default_state, open_body, params, None)
    assert_verified(rrd)
    printed = rerun_rrd("print", rrd, "-vv").stdout
    chunk = printed.split(f"- /{POINT_CLOUD}/samples -")[1].split("Chunk(")[0]
    assert "Points3D:positions" in chunk
    assert f"ViewContents/overrides/{POINT_CLOUD}/visualizers" in printed and "EntityBehavior:visible" in printed


def test_a_body_sunk_into_the_object_is_not_coloured_plausible():
    from chairs_gen.viz.samples import BOTH_OVER, ONE_OVER, PLAUSIBLE, plausibility_colors

    scores = {"penetration_depth": np.array([0.0, 0.0, 0.05]), "contact_value": np.array([0.0, 0.0, 0.05]),
              "body_penetration_max": np.array([0.005, 0.06, 0.0])}
    assert plausibility_colors(scores, 3) == [PLAUSIBLE, ONE_OVER, BOTH_OVER]


def test_spawn_starts_the_environments_viewer_or_says_why_not(monkeypatch, capsys, tmp_path):
    import subprocess as subprocess_module
    import sys

    from chairs_gen import cli

    started = []
    monkeypatch.setattr(subprocess_module, "Popen", lambda command: started.append(command))
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    cli._announce_recording(tmp_path / "s.rrd", spawn=True)
    assert started == [] and "the viewer cannot start here (no display" in capsys.readouterr().out
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setenv("PATH", "")  # not on PATH: the one beside this Python (the unactivated venv's)
    cli._announce_recording(tmp_path / "s.rrd", spawn=True)
    assert started == [[str(Path(sys.executable).with_name("rerun")), str(tmp_path / "s.rrd")]]
    assert "opened the viewer" in capsys.readouterr().out


def test_sample_trajectory_logs_the_denoising_steps(trained, tmp_path):
    """`--trajectory`: every kept body at each denoising step, on its own timeline."""
    data, checkpoint = trained
    rrd = tmp_path / "t.rrd"
    result = run_cli("sample", "--object", f"{data}:office_chair_0_002", "--checkpoint", str(checkpoint), "--n", "2",
                     "--no-filter", "--steps", "5", "--trajectory", "--rrd", str(rrd), "--out", str(tmp_path / "t.npz"),
                     "--quiet")
    assert result.returncode == 0, result.stderr
    assert_verified(rrd)
    printed = rerun_rrd("print", rrd, "-vv").stdout
    assert "index_name: denoising_step" in printed and "/samples/1/denoising" in printed
    steps = {line for line in printed.splitlines() if " - /samples/0/denoising -" in line}
    assert steps  # the step's bodies are logged per step


def test_recording_scores_are_a_sortable_table(open_body, ottoman, tmp_path):
    """The scores, one row per sample on the `sample` timeline, in a dataframe view (sortable by a
    click on a column's header) beside the plots and the markdown table."""
    from chairs_gen.viz.samples import write_samples_recording

    params = sitting_params(open_body, ottoman, batch=2)
    scores = {"penetration_depth": np.array([0.0, 0.03]), "contact_value": np.array([0.0, 0.0])}
    rrd = tmp_path / "s.rrd"
    write_samples_recording(rrd, ottoman, ottoman.default_state, open_body, params, scores)
    assert_verified(rrd)
    printed = rerun_rrd("print", rrd, "-vv").stdout
    assert "DataframeQuery:timeline" in printed
    assert " - /scores/samples/penetration_depth -" in printed
