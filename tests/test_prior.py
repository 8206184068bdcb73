"""The cVAE interaction prior (models/prior.py) and its training pairs (data/voxel_pairs.py)."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from conftest import run_cli, sitting_params
from chairs_gen.models.prior import (InteractionPrior, PriorConfig, PriorEnsemble, auroc, contrastive_loss,
                                     kl_divergence, penetration_loss, prior_loss)

# small enough for milliseconds per step, with every level of the paper's four
TINY = PriorConfig(resolutions=(16, 8, 4, 2), channels=(4, 8, 8, 16), latent=4, mlp_width=16, human_code=4)
PAIR_RESOLUTIONS = (32, 16, 8, 4)  # the default config's grids: a 16^3 cube keeps too little of a chair


def random_grids(config: PriorConfig, batch: int, seed: int = 0, fill: float = 0.1):
    g = torch.Generator().manual_seed(seed)
    grid = lambda r: (torch.rand(batch, 1, r, r, r, generator=g) < fill).float()
    return grid(config.resolutions[0]), [grid(r) for r in config.resolutions]


def test_encoder_and_decoder_shapes_at_every_level():
    torch.manual_seed(0)
    model = InteractionPrior(TINY).eval()
    objects, humans = random_grids(TINY, batch=3)
    shapes = {}
    for name, levels in (("encoder", model.encoder_levels), ("decoder", model.decoder_levels)):
        for i, level in enumerate(levels):
            level.register_forward_hook(lambda m, args, out, key=(name, i): shapes.__setitem__(key, tuple(out.shape)))
    logits, mu, logvar = model(objects, humans)
    res, ch = TINY.resolutions, TINY.channels
    for i, r in enumerate(res):
        assert shapes["encoder", i] == (3, ch[i], r // 2, r // 2, r // 2)  # strided conv halves
        width = max(ch[0] // 2, 1) if i == 0 else ch[i - 1]  # mirrors the encoder
        assert shapes["decoder", i] == (3, width, r, r, r)  # transposed conv doubles back to r
    assert logits.shape == (3, 1, res[0], res[0], res[0])
    assert mu.shape == logvar.shape == (3, TINY.latent)
    assert torch.allclose(model.score(objects, humans), mu.norm(dim=-1))


def test_human_voxels_enter_every_level():
    torch.manual_seed(0)
    model = InteractionPrior(TINY).eval()
    objects, humans = random_grids(TINY, batch=2)
    mu, _ = model.encode(objects, humans)
    z = torch.randn(2, TINY.latent)
    logits = model.decode(z, humans)
    for i, r in enumerate(TINY.resolutions):
        changed = list(humans)
        changed[i] = 1 - humans[i]  # only the human grid of resolution r differs
        assert not torch.allclose(model.encode(objects, changed)[0], mu), f"encoder ignores the human at {r}"
        assert not torch.allclose(model.decode(z, changed), logits), f"decoder ignores the human at {r}"
    with pytest.raises(ValueError, match="human grids"):
        model.encode(objects, humans[:-1])


def test_kl_closed_form():
    assert kl_divergence(torch.zeros(5, 4), torch.zeros(5, 4)).item() == 0.0
    g = torch.Generator().manual_seed(0)
    mu, logvar = torch.randn(6, 4, generator=g), torch.randn(6, 4, generator=g)
    posterior = torch.distributions.Normal(mu, torch.exp(0.5 * logvar))
    reference = torch.distributions.kl_divergence(posterior, torch.distributions.Normal(0.0, 1.0)).sum(-1).mean()
    assert torch.allclose(kl_divergence(mu, logvar), reference, atol=1e-5)


def test_penetration_equals_a_hand_count():
    # a 2^3 grid: the object is surely occupied at voxels 0, 1, 2 and half-sure at 3; the human
    # holds voxels 1, 2, 3, 7, so the expected overlap is 1 + 1 + 0.5 = 2.5 of 8 voxels
    logits = torch.full((1, 1, 2, 2, 2), -40.0)
    human = torch.zeros(1, 1, 2, 2, 2)
    flat_logits, flat_human = logits.view(-1), human.view(-1)
    flat_logits[[0, 1, 2]] = 40.0
    flat_logits[3] = 0.0
    flat_human[[1, 2, 3, 7]] = 1.0
    assert penetration_loss(logits, human).item() == pytest.approx(2.5 / 8, abs=1e-6)


def test_contrastive_term_is_a_hinge():
    real = torch.tensor([1.0, 1.0, 1.0, 2.0])
    perturbed = torch.tensor([2.5, 1.5, 0.5, 1.0])  # beyond the margin, inside it, reversed, reversed
    per_pair = [0.0, 0.5, 1.5, 2.0]  # max(0, real - perturbed + 1)
    assert contrastive_loss(real, perturbed, margin=1.0).item() == pytest.approx(np.mean(per_pair))
    assert contrastive_loss(real[:1], perturbed[:1], margin=1.0).item() == 0.0

    torch.manual_seed(0)
    model = InteractionPrior(TINY)
    objects, humans = random_grids(TINY, batch=2)
    perturbed_objects = objects.roll(3, dims=2)
    _, metrics = prior_loss(model, objects, humans, perturbed_objects, TINY)
    assert set(metrics) >= {"recon", "kl", "penetration", "contrastive", "loss", "score_real", "score_perturbed"}
    expected = (TINY.w_recon * metrics["recon"] + TINY.w_kl * metrics["kl"]
                + TINY.w_penetration * metrics["penetration"] + TINY.w_contrastive * metrics["contrastive"])
    assert metrics["loss"] == pytest.approx(expected, rel=1e-5)
    ablation = PriorConfig(**{**TINY.to_dict(), "contrastive": False})
    _, metrics = prior_loss(model, objects, humans, perturbed_objects, ablation)
    assert metrics["contrastive"] == 0.0
    assert metrics["loss"] == pytest.approx(metrics["recon"] + ablation.w_kl * metrics["kl"]
                                            + ablation.w_penetration * metrics["penetration"], rel=1e-5)


def save_prior(directory, config: PriorConfig, seed: int, body: str = "open") -> InteractionPrior:
    """A randomly initialised prior written as the trainer writes one (weights named "prior.*")."""
    from chairs_gen.train.checkpoint import save_checkpoint

    torch.manual_seed(seed)
    model = InteractionPrior(config).eval()
    save_checkpoint(directory, config={"kind": "prior", "model": {"config": config.to_dict(), "body": body}},
                    weights={f"prior.{k}": v for k, v in model.state_dict().items()})
    return model


def test_an_ensemble_scores_with_its_members_mean_and_round_trips(tmp_path):
    from chairs_gen.train.checkpoint import load_model, read_config, save_prior_ensemble

    wider = PriorConfig(**{**TINY.to_dict(), "channels": (6, 8, 12, 16)})  # same grids, other widths
    members = [save_prior(tmp_path / "a", TINY, seed=0), save_prior(tmp_path / "b", wider, seed=1)]
    save_prior_ensemble([tmp_path / "a", tmp_path / "b"], tmp_path / "ensemble")
    kind, ensemble = load_model(tmp_path / "ensemble")
    assert kind == "prior" and isinstance(ensemble, PriorEnsemble) and not ensemble.training
    assert ensemble.resolutions == TINY.resolutions
    objects, humans = random_grids(TINY, batch=6, seed=3)
    with torch.no_grad():
        each = [member.score(objects, humans) for member in members]
        assert not torch.allclose(each[0], each[1])  # two different scorers, or the mean says nothing
        # the file holds float16 weights: the members rounded the same way score as the ensemble
        for member in members:
            for tensor in member.state_dict().values():
                tensor.copy_(tensor.half().float())
        rounded = [member.score(objects, humans) for member in members]
        torch.testing.assert_close(ensemble.score(objects, humans), (rounded[0] + rounded[1]) / 2)
        torch.testing.assert_close(rounded[0], each[0], rtol=1e-2, atol=1e-3)
    assert all(v.dtype == torch.float16 for v in load_file(tmp_path / "ensemble" / "model.safetensors").values())
    assert all(p.dtype == torch.float32 for p in ensemble.parameters())
    config = read_config(tmp_path / "ensemble")
    assert config["model"]["body"] == "open"
    assert [m["source"] for m in config["model"]["members"]] == [str(tmp_path / "a"), str(tmp_path / "b")]
    assert config["model"]["members"][1]["model"]["config"]["channels"] == [6, 8, 12, 16]


def test_an_ensemble_refuses_members_that_do_not_fit_together(tmp_path):
    from chairs_gen.train.checkpoint import CheckpointError, load_model, save_prior_ensemble

    save_prior(tmp_path / "a", TINY, seed=0)
    save_prior(tmp_path / "coarse", PriorConfig(**{**TINY.to_dict(), "resolutions": (8, 4, 2), "channels": (4, 8, 8)}),
               seed=1)
    save_prior(tmp_path / "smplx", TINY, seed=2, body="smplx")
    with pytest.raises(CheckpointError, match="different resolutions"):
        save_prior_ensemble([tmp_path / "a", tmp_path / "coarse"], tmp_path / "out")
    with pytest.raises(CheckpointError, match="different bodies"):
        save_prior_ensemble([tmp_path / "a", tmp_path / "smplx"], tmp_path / "out")
    with pytest.raises(CheckpointError, match="at least two"):
        save_prior_ensemble([tmp_path / "a"], tmp_path / "out")
    save_prior_ensemble([tmp_path / "a", tmp_path / "a"], tmp_path / "pair")
    with pytest.raises(CheckpointError, match="already an ensemble"):
        save_prior_ensemble([tmp_path / "pair", tmp_path / "a"], tmp_path / "out")
    assert not (tmp_path / "out").exists()
    # a config that names a third member whose weights are not in the file: said exactly
    config_path = tmp_path / "pair" / "config.json"
    config = json.loads(config_path.read_text())
    config["model"]["members"].append(config["model"]["members"][0])
    config_path.write_text(json.dumps(config))
    with pytest.raises(CheckpointError, match=r"missing \d+ tensor\(s\) \(members\.2\."):
        load_model(tmp_path / "pair")
    cli = run_cli("ensemble", str(tmp_path / "a"), "--out", str(tmp_path / "out"))
    assert cli.returncode == 2 and "at least two" in cli.stderr and "Traceback" not in cli.stderr
    assert not (tmp_path / "out").exists()


def brute_force_auroc(real, fake) -> float:
    pairs = [1.0 if f > r else 0.5 if f == r else 0.0 for r, f in itertools.product(real, fake)]
    return sum(pairs) / len(pairs)


def test_auroc_against_brute_force():
    rng = np.random.default_rng(0)
    for trial in range(5):
        real = rng.integers(0, 6, size=rng.integers(1, 30))  # small integers: many ties
        fake = rng.integers(1, 8, size=rng.integers(1, 30))
        assert auroc(real, fake) == pytest.approx(brute_force_auroc(real, fake), abs=1e-12)
    real, fake = rng.normal(size=50), rng.normal(0.5, size=40)
    assert auroc(torch.tensor(real), torch.tensor(fake)) == pytest.approx(brute_force_auroc(real, fake), abs=1e-12)
    assert auroc([0, 1], [2, 3]) == 1.0 and auroc([2, 3], [0, 1]) == 0.0 and auroc([1, 1], [1]) == 0.5


# ----------------------------------------------------------------------------- voxel pairs
@pytest.fixture(scope="module")
def pairs_dataset(tmp_path_factory, open_body):
    """A prepared dataset written directly: an armchair (rigid) and an office chair (articulated),
    eight people each sitting upright at different depths on the seat (states random)."""
    from chairs_gen.data.prepared import PreparedDataset, object_entry, write_manifest, write_shard
    from chairs_gen.objects.procedural import generate_object, write_object

    root = tmp_path_factory.mktemp("prior_pairs")
    entries, shards = [], []
    for family in ("armchair", "office_chair"):
        obj = generate_object(family, 0, 0)
        write_object(obj, root / "objects")
        states = obj.random_states(8, torch.Generator().manual_seed(1))
        bodies = [sitting_params(open_body, obj, states[k], forward=0.04 + 0.015 * k) for k in range(8)]
        arrays = {k: np.concatenate([b.axis_angle()[k] for b in bodies]) for k in ("transl", "global_orient", "body_pose", "betas")}
        arrays["joint_values"] = states.numpy()
        arrays["program"] = np.array(["sit_upright"] * 8)
        shards.append(write_shard(root, obj.name, "train", arrays))
        entries.append(object_entry(obj, "train", ["sit_upright"]))
    write_manifest(root, "test-prior", entries, shards, body=open_body.name, seed=0, provenance={})
    return PreparedDataset(root, "train")


@pytest.fixture(scope="module")
def cached_pairs(pairs_dataset, open_body, tmp_path_factory):
    from chairs_gen.data.voxel_pairs import VoxelPairs

    path = tmp_path_factory.mktemp("prior_cache") / "pairs.npz"
    return VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS).precompute(path), path


def seat_region(resolution: int) -> np.ndarray:
    """Voxels of the column under the pelvis (the grid's centre): 20 x 20 cm, 0-40 cm down."""
    axis = (np.arange(resolution) + 0.5) * 2.0 / resolution - 1.0
    x, y, z = np.meshgrid(axis, axis, axis, indexing="ij")
    return (np.abs(x) < 0.1) & (np.abs(y) < 0.1) & (z < 0) & (z > -0.4)


def test_real_objects_fill_the_seat_under_the_pelvis_more_than_perturbed(cached_pairs):
    pairs, _ = cached_pairs
    region = torch.from_numpy(seat_region(PAIR_RESOLUTIONS[0]))
    items = [pairs[i] for i in range(len(pairs))]
    real = np.array([item["object"][0][region].sum().item() for item in items])
    perturbed = np.array([item["perturbed"][0][region].sum().item() for item in items])
    assert real.min() > 0  # every sitter has a seat under them
    assert real.mean() > 1.2 * perturbed.mean()
    human = items[0]["human"]
    assert [tuple(h.shape) for h in human] == [(1, r, r, r) for r in PAIR_RESOLUTIONS]
    assert all(((h == 0) | (h == 1)).all() for h in human) and human[0].sum() > 0
    # the seated bodies rest on, not in, their chairs; moved chairs run into them
    overlap = lambda key: np.array([(item[key] * item["human"][0]).sum().item() for item in items])
    assert overlap("object").max() <= 2
    assert overlap("perturbed").mean() > 5 * max(overlap("object").mean(), 1)


def test_negative_plausibility_follows_the_perturbation(pairs_dataset, open_body):
    from chairs_gen.data.voxel_pairs import Perturbation, VoxelPairs
    from chairs_gen.eval.prior import negative_plausibility

    # no displacement and no new state: every negative is its real pair, scored the same way
    still = Perturbation(translation=(0.0, 0.0), yaw_probability=0.0, state_probability=0.0)
    real_ok, negative_ok = negative_plausibility(VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS,
                                                            perturbation=still), open_body, batch_size=5)
    assert real_ok.mean() > 0.5  # people resting on the seat surface pass the plausibility criterion
    np.testing.assert_array_equal(negative_ok, real_ok)
    # the object moved 3 m away: nothing is within 2 cm of the body, no negative is plausible
    far = Perturbation(translation=(3.0, 3.5))
    real_far, negative_far = negative_plausibility(VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS,
                                                              perturbation=far), open_body)
    np.testing.assert_array_equal(real_far, real_ok)
    assert not negative_far.any()


def test_pairs_are_deterministic_per_index_and_seed(cached_pairs, pairs_dataset, open_body):
    from chairs_gen.data.voxel_pairs import VoxelPairs

    pairs, _ = cached_pairs
    fresh = VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS)  # no cache: voxelised on demand
    other_seed = VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS, seed=1)
    for index in (3, 12):
        cached, computed, again = pairs[index], fresh[index], fresh[index]
        for key in ("object", "perturbed"):
            assert torch.equal(cached[key], computed[key]) and torch.equal(computed[key], again[key])
        assert all(torch.equal(a, b) for a, b in zip(cached["human"], computed["human"]))
        assert cached["object_id"] == computed["object_id"]
        reseeded = other_seed[index]
        assert torch.equal(reseeded["object"], computed["object"])
        assert not torch.equal(reseeded["perturbed"], computed["perturbed"])


def test_precompute_loads_a_matching_cache(cached_pairs, pairs_dataset, open_body, monkeypatch):
    from chairs_gen.data.voxel_pairs import VoxelPairs

    pairs, path = cached_pairs
    with np.load(path, allow_pickle=False) as data:
        assert data["object"].dtype == np.uint8 and data["object"].shape == (len(pairs), PAIR_RESOLUTIONS[0] ** 3 // 8)
    monkeypatch.setattr(VoxelPairs, "compute", lambda *a: pytest.fail("a matching cache is recomputed"))
    loaded = VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS).precompute(path)
    assert torch.equal(loaded[5]["perturbed"], pairs[5]["perturbed"])
    with pytest.raises(pytest.fail.Exception):  # another seed does not match the cache
        VoxelPairs(pairs_dataset, open_body, PAIR_RESOLUTIONS, seed=2).precompute(path)


def test_short_training_scores_real_pairs_lower_than_perturbed(cached_pairs):
    """The issue's test: the prior's score is lower for real than for perturbed pairs after a
    short training (on the training pairs)."""
    from torch.utils.data import DataLoader

    pairs, _ = cached_pairs
    config = PriorConfig(resolutions=PAIR_RESOLUTIONS, channels=(4, 8, 8, 16), latent=4, mlp_width=16, human_code=4)
    torch.manual_seed(0)
    model = InteractionPrior(config)
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-3)
    everything = next(iter(DataLoader(pairs, batch_size=len(pairs))))

    def scores():
        model.eval()
        with torch.no_grad():
            real = model.score(everything["object"], everything["human"])
            perturbed = model.score(everything["perturbed"], everything["human"])
        model.train()
        return real, perturbed

    loader = DataLoader(pairs, batch_size=8, shuffle=True, generator=torch.Generator().manual_seed(0))
    for epoch in range(40):  # 80 steps: the pairs are apart after ~50
        for batch in loader:
            loss, _ = prior_loss(model, batch["object"], batch["human"], batch["perturbed"], config)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    real, perturbed = scores()
    assert real.mean() < perturbed.mean() - 0.5 * config.margin
    assert auroc(real, perturbed) > 0.8


# ----------------------------------------------------------------------------- training augmentation
def box_surface(centre, half, count: int = 20000, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Oriented samples (1, N, 3) on an axis-aligned box's faces, with outward normals."""
    g = torch.Generator().manual_seed(seed)
    axis = torch.randint(0, 3, (count,), generator=g)
    sign = torch.where(torch.rand(count, generator=g) < 0.5, -1.0, 1.0)
    local = (torch.rand(count, 3, generator=g) * 2 - 1)
    local[torch.arange(count), axis] = sign
    normals = torch.zeros(count, 3)
    normals[torch.arange(count), axis] = sign
    return (torch.tensor(centre) + local * torch.tensor(half))[None], normals[None]


def test_mirroring_a_grid_equals_voxelising_the_mirrored_geometry():
    """The mirror augmentation is exact: flipping the grid's Y axis is the occupancy of the
    geometry reflected across the XZ plane (the cube is centred on the pelvis)."""
    from chairs_gen.body.voxels import surface_occupancy

    points, normals = box_surface((0.1, 0.23, -0.3), (0.3, 0.17, 0.1))
    reflect = torch.tensor([1.0, -1.0, 1.0])
    frame = torch.eye(4)[None]
    for resolution in (32, 16, 8):
        grid = surface_occupancy(points, normals, frame, resolution)
        mirrored = surface_occupancy(points * reflect, normals * reflect, frame, resolution)
        assert grid.sum() > 0 and not torch.equal(grid, mirrored)  # the box is off the plane
        assert torch.equal(grid.flip(-2), mirrored)


def test_displacement_moves_each_voxel_by_the_rigid_transform():
    """A voxel's content lands where the transform sends its centre: yaw about +Z counter-clockwise,
    then the shift; whole-voxel shifts are exact translations with empty voxels coming in."""
    from chairs_gen.data.voxel_pairs import displace_occupancy

    r, cell = 32, 2.0 / 32
    centre = lambda i: (i + 0.5) * cell - 1.0
    grid = torch.zeros(1, 1, r, r, r)
    i, j, k = 22, 16, 10  # x = +0.40625, y = +0.03125
    grid[0, 0, i, j, k] = 1
    quarter = displace_occupancy(grid, torch.tensor([math.pi / 2]), torch.tensor([[0.25, 0.0]]))
    moved = torch.nonzero(quarter[0, 0]).tolist()
    # (x, y) -> (-y, x) + (0.25, 0): the voxel centre at (-0.03125 + 0.25, 0.40625)
    expected = [round((c + 1.0) / cell - 0.5) for c in (-centre(j) + 0.25, centre(i), centre(k))]
    assert moved == [expected]
    assert torch.equal(displace_occupancy(grid, torch.zeros(1), torch.zeros(1, 2)), grid)
    random = (torch.rand(2, 1, r, r, r, generator=torch.Generator().manual_seed(0)) < 0.2).float()
    shifted = displace_occupancy(random, torch.zeros(2), torch.tensor([[3 * cell, 0.0], [0.0, -2 * cell]]))
    assert torch.equal(shifted[0, :, 3:], random[0, :, :-3]) and shifted[0, :, :3].sum() == 0
    assert torch.equal(shifted[1, :, :, :-2], random[1, :, :, 2:]) and shifted[1, :, :, -2:].sum() == 0


def test_displaced_grid_agrees_with_revoxelising_the_moved_object():
    """A fresh negative (the real grid resampled) is close to voxelising the moved object anew."""
    from chairs_gen.body.voxels import surface_occupancy
    from chairs_gen.data.voxel_pairs import displace_occupancy
    from chairs_gen.geometry import rotation_z, transform_points, transform_vectors
    from chairs_gen.objects.procedural import generate_object

    obj = generate_object("armchair", 0, 0)
    surface = obj.surface_points(obj.default_state, 30000, seed=0)
    frame = torch.eye(4, dtype=surface.points.dtype)[None]
    frame[0, 2, 3] = 0.45  # a pelvis above the seat
    yaw, shift = 0.6, (0.12, -0.2)
    moved = rotation_z(torch.tensor(yaw, dtype=frame.dtype)).clone()
    moved[:2, 3] = torch.tensor(shift, dtype=frame.dtype)
    moved = frame[0] @ moved @ torch.linalg.inv(frame[0])  # the move is about the pelvis's vertical
    grid = surface_occupancy(surface.points, surface.normals, frame, 32).float()[:, None]
    revoxelised = surface_occupancy(transform_points(moved, surface.points), transform_vectors(moved, surface.normals),
                                    frame, 32).float()[:, None]
    resampled = displace_occupancy(grid, torch.tensor([yaw]), torch.tensor([shift]))
    iou = float((resampled * revoxelised).sum() / ((resampled + revoxelised) > 0).sum())
    assert resampled.sum() > 100 and iou > 0.7
    assert float((grid * revoxelised).sum() / ((grid + revoxelised) > 0).sum()) < 0.3  # it did move


def test_augmentation_applies_in_training_only_and_follows_the_draws():
    from chairs_gen.data.voxel_pairs import augment_pairs, augmentation_draws
    from chairs_gen.train.prior_task import PriorModel

    objects, human = random_grids(TINY, 6, seed=3)
    perturbed, _ = random_grids(TINY, 6, seed=4)
    draws = augmentation_draws(6, torch.Generator().manual_seed(0), mirror=True, fresh_negatives=0.5)
    again = augmentation_draws(6, torch.Generator().manual_seed(0), mirror=True, fresh_negatives=0.5)
    assert all(torch.equal(draws[k], again[k]) for k in draws)
    draws["mirror"] = torch.tensor([True, False, True, False, False, False])
    draws["fresh"] = torch.tensor([False, False, True, True, False, False])
    o, p, h = augment_pairs(objects, perturbed, human, draws)
    assert torch.equal(o[0], objects[0].flip(-2)) and torch.equal(o[1], objects[1])
    assert all(torch.equal(a[0], b[0].flip(-2)) and torch.equal(a[4], b[4]) for a, b in zip(h, human))
    assert torch.equal(p[1], perturbed[1]) and not torch.equal(p[3], perturbed[3]) and torch.equal(p[4], perturbed[4])
    # none: the fraction follows the setting; no mirror when mirroring is off
    many = augmentation_draws(4000, torch.Generator().manual_seed(1), mirror=False, fresh_negatives=0.25)
    assert not many["mirror"].any() and abs(float(many["fresh"].float().mean()) - 0.25) < 0.03
    distance = many["shift"].norm(dim=-1)
    assert distance.min() >= 0.10 - 1e-6 and distance.max() <= 0.30 + 1e-6
    turned = many["yaw"] != 0
    assert abs(float(turned.float().mean()) - 0.5) < 0.03
    assert many["yaw"][turned].abs().min() >= math.radians(20) - 1e-6 and many["yaw"].abs().max() <= math.radians(60) + 1e-6

    model = PriorModel(TINY)
    batch = {"object": objects, "perturbed": perturbed, "human": human}
    model.eval()
    assert model(batch, draws)[1] == model(batch, {})[1]  # evaluation ignores the draws
    model.train()
    torch.manual_seed(0)
    augmented = model(batch, draws)[1]
    torch.manual_seed(0)
    by_hand = model({"object": o, "perturbed": p, "human": h}, {})[1]
    assert augmented == by_hand
