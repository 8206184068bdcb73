"""Voxels, penetration / contact measures and penetration removal on a seated open body."""

import math

import numpy as np
import point_cloud_utils as pcu
import pytest
import torch

from chairs_gen.body.voxels import body_frame, voxel_centres, voxelize
from chairs_gen.interaction import remove_penetration, score_interactions
from chairs_gen.interaction.removal import RemovalConfig
from chairs_gen.objects.procedural import generate_object
from conftest import sitting_params


@pytest.fixture(scope="module")
def chair():
    return generate_object("dining_chair", seed=1)


def exact_inside(points: np.ndarray, meshes) -> np.ndarray:
    return np.min([pcu.signed_distance_to_mesh(points, m.vertices, m.faces)[0] for m in meshes], axis=0) < 0


@pytest.mark.parametrize("resolution", [64, 32])
def test_voxels_agree_with_an_exact_inside_test(open_body, chair, resolution):
    params = sitting_params(open_body, chair)
    out = open_body(params)
    surface = chair.surface_points(chair.default_state, 30000, seed=0)
    vox = voxelize(out.vertices, open_body.faces, out.joints[:, 0], params.global_orient, surface, (resolution,))
    centres = voxel_centres(vox.frame, resolution)[0].double().numpy()
    import trimesh

    body_mesh = trimesh.Trimesh(out.vertices[0].detach().numpy(), open_body.faces.numpy(), process=False)
    body_exact = exact_inside(centres, [body_mesh]).reshape((resolution,) * 3)
    object_exact = exact_inside(centres, chair.posed_meshes()).reshape((resolution,) * 3)
    assert body_exact.sum() > 20  # the test sees a body
    assert (vox.body[resolution][0].numpy() == body_exact).mean() >= 0.99
    assert (vox.object[resolution][0].numpy() == object_exact).mean() >= 0.99
    # and the occupied volume is the body's volume
    volume = vox.body[resolution][0].sum().item() * (2.0 / resolution) ** 3
    assert abs(volume - body_mesh.volume) < 0.15 * body_mesh.volume


def test_prior_scores_read_the_grids_voxelize_gives(open_body, chair):
    """`prior_scores` rasterises the object only at the prior's top resolution, as its training
    pairs are built; its scores must be those of the prior on `voxelize`'s full grids."""
    from chairs_gen.sampling import default_model_dir, load_prior, prior_scores

    prior, _ = load_prior(default_model_dir("prior"))
    params = sitting_params(open_body, chair, batch=3)
    params.transl[1, 2] -= 0.15  # sunk into the seat
    params.transl[2, 0] += 0.6  # in front of the chair, in the air
    out = open_body(params)
    state = chair.default_state
    scores = prior_scores(prior, open_body, out.vertices, out.joints, params, chair, state, chunk=2)
    resolutions = prior.resolutions
    grids = voxelize(out.vertices, open_body.faces, out.joints[:, 0], params.global_orient,
                     chair.surface_points(state[None], 30000, seed=0), resolutions)
    with torch.no_grad():
        expected = prior.score(grids.object[resolutions[0]][:, None].float(),
                               [grids.body[r][:, None].float() for r in resolutions])
    torch.testing.assert_close(scores, expected, atol=0, rtol=0)
    assert scores.shape == (3,) and (scores.max() - scores.min()) > 0.1  # the three bodies tell apart


def test_fill_enclosed_is_scipys_fill_holes():
    from scipy import ndimage

    from chairs_gen.body.voxels import fill_enclosed

    shell = np.zeros((24, 24, 24), dtype=bool)
    shell[4:20, 4:20, 4:20] = True
    shell[6:18, 6:18, 6:18] = False  # a closed box: its inside is filled
    leaky = shell.copy()
    leaky[4:6, 10, 10] = False  # one hole through a wall: its inside stays empty
    grids = [shell, leaky] + [np.random.default_rng(seed).random((20, 24, 28)) > 0.6 for seed in range(3)]
    for grid in grids:
        np.testing.assert_array_equal(fill_enclosed(grid), ndimage.binary_fill_holes(grid))
    assert fill_enclosed(shell)[10, 10, 10] and not fill_enclosed(leaky)[10, 10, 10]


def test_voxel_grid_follows_pelvis_and_heading(open_body, chair):
    params = sitting_params(open_body, chair)
    out = open_body(params)
    frame = body_frame(out.joints[:, 0], params.global_orient)
    torch.testing.assert_close(frame[0, :3, 3], out.joints[0, 0])
    np.testing.assert_allclose(frame[0, :3, 0].numpy(), [1, 0, 0], atol=1e-5)  # seated person faces +X
    turn = torch.tensor([[math.cos(1.0), -math.sin(1.0), 0], [math.sin(1.0), math.cos(1.0), 0], [0, 0, 1.0]])
    turned = body_frame(out.joints[:, 0], turn @ params.global_orient)
    np.testing.assert_allclose(turned[0, :3, 0].numpy(), [math.cos(1.0), math.sin(1.0), 0], atol=1e-5)


def test_measures_for_resting_lifted_and_sunk_bodies(open_body, ottoman):
    chair = ottoman
    base = sitting_params(open_body, chair)
    sinks = torch.tensor([0.0, -0.10, 0.05])  # resting, lifted 10 cm, sunk 5 cm
    params = base.map(lambda t: t.expand(3, *t.shape[1:]).clone())
    params.transl[:, 2] -= sinks
    out = open_body(params)
    scores = score_interactions(out.vertices, open_body.faces, chair, chair.default_state)
    resting, lifted, sunk = 0, 1, 2
    assert scores.contact[resting] == 1 and scores.contact[sunk] == 1 and scores.contact[lifted] == 0
    assert float(scores.contact_value[lifted]) == pytest.approx(0.10, abs=0.01)
    assert float(scores.contact_value[resting]) < 0.005 and float(scores.contact_value[sunk]) == 0
    assert float(scores.non_collision[lifted]) == 1.0 and float(scores.non_collision[sunk]) < 0.99
    assert float(scores.body_penetration_max[sunk]) == pytest.approx(0.05, abs=0.012)
    assert float(scores.body_penetration_max[lifted]) == 0 and float(scores.penetration_depth[lifted]) == 0
    assert 0.02 < float(scores.penetration_depth[sunk]) < 0.08  # the seat's surface inside the body
    assert 0 < float(scores.body_penetration_mean[sunk]) <= float(scores.body_penetration_max[sunk])


def test_measures_per_body_state_pair(open_body, tmp_path):
    from chairs_gen.objects import load_object
    from conftest import write_urdf

    # a thick block on a 10 cm lift, so that depth inside it is not capped by its thickness
    lift = load_object(write_urdf(tmp_path / "lift.urdf", """
    <link name="base"><visual><origin xyz="0 0 0.05"/><geometry><box size="0.3 0.4 0.1"/></geometry></visual></link>
    <link name="seat"><visual><origin xyz="0 0 0.25"/><geometry><box size="0.36 0.5 0.3"/></geometry></visual></link>
    <joint name="lift" type="prismatic"><parent link="base"/><child link="seat"/><axis xyz="0 0 1"/>
      <limit lower="0" upper="0.1" effort="1" velocity="1"/></joint>"""))
    low, high = lift.state({"lift": 0.0}), lift.state({"lift": 0.1})
    params = sitting_params(open_body, lift, low)
    both = params.map(lambda t: t.expand(2, *t.shape[1:]).clone())
    out = open_body(both)
    scores = score_interactions(out.vertices, open_body.faces, lift, torch.stack([low, high]))
    # the same body at the raised seat is 10 cm deeper in it
    assert float(scores.body_penetration_max[0]) < 0.02
    assert float(scores.body_penetration_max[1] - scores.body_penetration_max[0]) == pytest.approx(0.1, abs=0.01)
    assert float(scores.non_collision[1]) < float(scores.non_collision[0])


def test_penetrating_volume_from_voxels(open_body, chair):
    base = sitting_params(open_body, chair)
    params = base.map(lambda t: t.expand(2, *t.shape[1:]).clone())
    params.transl[1, 2] -= 0.06
    out = open_body(params)
    surface = chair.surface_points(chair.default_state, 30000, seed=0)
    vox = voxelize(out.vertices, open_body.faces, out.joints[:, 0], params.global_orient, surface, (64,))
    scores = score_interactions(out.vertices, open_body.faces, chair, chair.default_state, voxels=vox)
    assert float(scores.penetration_volume[1]) > float(scores.penetration_volume[0]) + 1e-3


def test_penetration_removal(open_body):
    chair = generate_object("armchair", seed=0)  # a thick cushion: depth is not capped by a thin seat
    resting = sitting_params(open_body, chair, forward=0.1)  # clear of the backrest
    clean = score_interactions(open_body(resting).vertices, open_body.faces, chair, chair.default_state)
    assert float(clean.body_penetration_max[0]) < 0.02
    sunk = sitting_params(open_body, chair, sink=0.05, forward=0.1)
    before = score_interactions(open_body(sunk).vertices, open_body.faces, chair, chair.default_state)
    fixed = remove_penetration(sunk, open_body, chair, chair.default_state)
    after_out = open_body(fixed)
    after = score_interactions(after_out.vertices, open_body.faces, chair, chair.default_state)
    assert 0.04 < float(before.body_penetration_max[0]) < 0.08
    assert float(after.body_penetration_max[0]) < 0.01
    assert float(after.contact[0]) == 1  # still sitting on the seat
    moved = (after_out.joints - open_body(sunk).joints).norm(dim=-1)
    assert float(moved.max()) < 0.10


def test_removal_leaves_a_clean_pose_unchanged(open_body):
    chair = generate_object("dining_chair", seed=1)
    clean = sitting_params(open_body, chair, sink=-0.01)  # 1 cm above the seat
    fixed = remove_penetration(clean, open_body, chair, chair.default_state, RemovalConfig(steps=5))
    moved = (open_body(fixed).vertices - open_body(clean).vertices).norm(dim=-1)
    assert float(moved.max()) < 1e-3


def test_move_into_contact_lowers_a_floating_body_onto_a_flat_seat(open_body, ottoman):
    from chairs_gen.interaction.removal import move_into_contact

    base = sitting_params(open_body, ottoman)
    # floating 4 and 7 cm (nearer than the calves, which hang 9 cm before its front), resting, sunk 3 cm
    lifts = torch.tensor([0.04, 0.07, 0.0, -0.03])
    params = base.map(lambda t: t.expand(4, *t.shape[1:]).clone())
    params.transl[:, 2] += lifts
    state = ottoman.default_state
    before = score_interactions(open_body(params).vertices, open_body.faces, ottoman, state)
    moved = move_into_contact(params, open_body, ottoman, state, gap=0.005)
    after = score_interactions(open_body(moved).vertices, open_body.faces, ottoman, state)
    floating = slice(0, 2)
    # the nearest vertex (the seat of the pants) is over the flat top, whose normal is +z: the body
    # comes straight down by its distance less the gap, and ends that gap above the top
    drop = params.transl[floating] - moved.transl[floating]
    torch.testing.assert_close(drop[:, :2], torch.zeros(2, 2), atol=1e-4, rtol=0)
    torch.testing.assert_close(drop[:, 2], before.contact_value[floating] - 0.005, atol=1e-4, rtol=0)
    torch.testing.assert_close(after.contact_value[floating], torch.full((2,), 0.005), atol=1.5e-3, rtol=0)
    assert (after.contact[floating] == 1).all() and (after.body_penetration_max[floating] < 0.005).all()
    # a body already touching, or inside, is left where it is; no pose changes
    torch.testing.assert_close(moved.transl[2:], params.transl[2:])
    for name in ("global_orient", "body_pose", "betas"):
        assert torch.equal(getattr(moved, name), getattr(params, name))
