"""The open (anny-derived) body against facts about SMPL-X and human anatomy."""

import math

import numpy as np
import torch
import trimesh

from chairs_gen.body.params import BodyParams
from chairs_gen.body.skeleton import SMPLX_JOINT_NAMES, SMPLX_PARENTS
from chairs_gen.geometry import axis_angle_to_matrix


def test_structure_is_smplx(open_body):
    assert open_body.joint_names == SMPLX_JOINT_NAMES
    assert tuple(open_body.parents.tolist()) == SMPLX_PARENTS
    torch.testing.assert_close(open_body.lbs_weights.sum(1), torch.ones(open_body.num_vertices), atol=1e-5, rtol=0)
    assert open_body.lbs_weights[:, SMPLX_JOINT_NAMES.index("jaw")].abs().max() == 0  # anny has no jaw bone
    rows = open_body.J_regressor.sum(1)
    torch.testing.assert_close(rows, torch.ones(55), atol=1e-3, rtol=0)  # affine regressor


def test_zero_pose_is_a_t_pose_in_the_native_frame(open_body):
    out = open_body(BodyParams.identity())
    j = {n: out.joints[0, i] for i, n in enumerate(SMPLX_JOINT_NAMES)}
    for side in ("left", "right"):
        assert abs(float(j[f"{side}_wrist"][1] - j[f"{side}_shoulder"][1])) < 0.05  # arms horizontal
        assert abs(float(j[f"{side}_elbow"][1] - j[f"{side}_shoulder"][1])) < 0.05
    assert j["left_wrist"][0] > 0.5 and j["right_wrist"][0] < -0.5  # left is +X
    assert j["head"][1] > j["neck"][1] > j["spine3"][1] > j["pelvis"][1] > j["left_knee"][1] > j["left_ankle"][1]  # Y up
    assert j["left_foot"][2] > j["left_ankle"][2] + 0.05  # toes point forward (+Z)


def test_knee_flexion_moves_the_ankle_backwards_as_in_smplx(open_body):
    p = BodyParams.identity()
    knee = SMPLX_JOINT_NAMES.index("left_knee")
    p.body_pose[0, knee - 1] = axis_angle_to_matrix(torch.tensor([math.pi / 2, 0.0, 0.0]))
    rest, bent = open_body(BodyParams.identity()).joints[0], open_body(p).joints[0]
    ankle = SMPLX_JOINT_NAMES.index("left_ankle")
    shin = float((rest[ankle] - rest[knee]).norm())
    assert float(bent[ankle, 2]) < float(rest[knee, 2]) - 0.8 * shin  # behind the knee
    assert abs(float(bent[ankle, 1] - rest[knee, 1])) < 0.25 * shin  # at knee height
    torch.testing.assert_close(bent[ankle] - bent[knee], (rest[ankle] - rest[knee]).norm() * (bent[ankle] - bent[knee]) /
                               (bent[ankle] - bent[knee]).norm(), atol=1e-4, rtol=0)  # bone length kept


def test_template_is_mirror_symmetric_and_watertight(open_body):
    v = open_body.v_template.numpy()
    mirrored = v * np.array([-1.0, 1.0, 1.0])
    distance, _ = trimesh.Trimesh(v, open_body.faces.numpy(), process=False).nearest.vertex(mirrored)
    assert np.percentile(distance, 99) < 0.01 and distance.max() < 0.02
    assert trimesh.Trimesh(v, open_body.faces.numpy(), process=False).is_watertight


def test_shape_space_spans_human_statures(open_body):
    statures = []
    for k in range(3):
        for s in (-2.0, 2.0):
            betas = torch.zeros(1, 10)
            betas[0, k] = s
            statures.append(float(open_body.stature(betas)))
    spans = [abs(statures[2 * k + 1] - statures[2 * k]) for k in range(3)]
    assert max(spans) >= 0.25
    assert 1.5 < float(open_body.stature()) < 1.9


def test_joints_follow_shape_linearly(open_body):
    betas = torch.randn(4, 10)
    p = BodyParams.identity(4)
    p.betas = betas
    out = open_body(p)
    # joints = regressor . shaped vertices, and that is linear in betas
    shaped = open_body.v_template + torch.einsum("vck,bk->bvc", open_body.shapedirs, betas)
    torch.testing.assert_close(out.joints, torch.einsum("jv,bvc->bjc", open_body.J_regressor, shaped), atol=1e-4, rtol=0)


def test_vertex_groups_lie_where_their_names_say(open_body):
    v = open_body.v_template
    j = open_body.joint_template
    g = open_body.vertex_groups
    idx = SMPLX_JOINT_NAMES.index
    assert (v[g["gluteus"], 2] < j[idx("pelvis"), 2]).all() and (v[g["gluteus"], 1] < j[idx("spine1"), 1]).all()
    assert (v[g["back"], 2] < j[idx("spine2"), 2]).all()
    assert (v[g["back"], 1] > j[idx("pelvis"), 1]).all() and (v[g["back"], 1] < j[idx("neck"), 1]).all()
    for side, sign in (("left", 1), ("right", -1)):
        hand = v[g[f"{side}_hand"]]
        assert (sign * hand[:, 0] > sign * j[idx(f"{side}_elbow"), 0]).all()
        assert (hand - j[idx(f"{side}_wrist")]).norm(dim=1).max() < 0.25
    feet = v[g["feet"]]
    assert (feet[:, 1] < j[idx("left_knee"), 1] - 0.2).all()
    thighs = v[g["thighs"]]
    # between the hips and the knees (the kneecap, driven by the thigh, reaches ~6 cm below the joint)
    assert (thighs[:, 1] < j[idx("pelvis"), 1] + 0.05).all() and (thighs[:, 1] > j[idx("left_knee"), 1] - 0.08).all()


def test_cached_file_is_small_and_loads_fast(open_body):
    import time
    from pathlib import Path

    from chairs_gen.body.open_body import load_open_body

    path = Path(open_body.metadata["file"])
    assert path.stat().st_size < 20e6
    start = time.perf_counter()
    load_open_body()
    assert time.perf_counter() - start < 1.0


def test_to_canonical_turns_every_vertex_about_the_origin(open_body):
    """Native -> canonical is a rotation of the space: each vertex and joint of the turned bodies is
    the native one turned (the root pivots at the pelvis J0, which the translation makes up for)."""
    from chairs_gen.body.frames import NATIVE_TO_CANONICAL, to_canonical

    g = torch.Generator().manual_seed(0)
    native = BodyParams.from_axis_angle(torch.randn(3, 3, generator=g), 0.5 * torch.randn(3, 3, generator=g),
                                        0.2 * torch.randn(3, 63, generator=g), betas=torch.randn(3, 10, generator=g))
    turned = to_canonical(native, open_body.rest_joints(native.betas)[:, 0])
    with torch.no_grad():
        before, after = open_body(native), open_body(turned)
    r = NATIVE_TO_CANONICAL
    assert float(open_body.rest_joints(native.betas)[:, 0].norm(dim=-1).min()) > 0.02  # J0 off the origin
    torch.testing.assert_close(after.vertices, before.vertices @ r.T, atol=1e-5, rtol=0)
    torch.testing.assert_close(after.joints, before.joints @ r.T, atol=1e-5, rtol=0)
