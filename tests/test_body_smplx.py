"""The SMPL-X body model path, on a fake model file with the exact SMPL-X keys and shapes."""

import numpy as np
import pytest
import smplx
import torch

from chairs_gen.body.skeleton import SMPLX_JOINT_NAMES, SMPLX_PARENTS
from chairs_gen.body.smplx_files import load_smplx_model
from chairs_gen.errors import ChairsGenError
from conftest import write_fake_smplx
from test_body_params import random_params


@pytest.fixture(scope="module")
def fake_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("models")
    write_fake_smplx(folder / "smplx" / "SMPLX_NEUTRAL.npz")
    write_fake_smplx(folder / "smplx" / "SMPLX_FEMALE.npz", seed=1)
    return folder


def test_forward_matches_the_smplx_package(fake_dir):
    ours = load_smplx_model(fake_dir)
    assert ours.joint_names == SMPLX_JOINT_NAMES and tuple(ours.parents.tolist()) == SMPLX_PARENTS
    reference = smplx.SMPLX(str(fake_dir / "smplx" / "SMPLX_NEUTRAL.npz"), use_pca=False, flat_hand_mean=True,
                            num_betas=10, num_expression_coeffs=10, use_face_contour=False, batch_size=3)
    p = random_params(3, seed=4)
    aa = {k: torch.tensor(v) for k, v in p.axis_angle().items()}
    expected = reference(betas=aa["betas"], global_orient=aa["global_orient"], body_pose=aa["body_pose"],
                         left_hand_pose=aa["left_hand_pose"], right_hand_pose=aa["right_hand_pose"],
                         transl=aa["transl"], return_verts=True)
    out = ours(p)
    torch.testing.assert_close(out.vertices, expected.vertices, atol=2e-5, rtol=1e-4)
    torch.testing.assert_close(out.joints, expected.joints[:, :55], atol=2e-5, rtol=1e-4)


def test_vertex_subset_equals_the_full_forward(fake_dir):
    model = load_smplx_model(fake_dir)
    p = random_params(2, seed=5)
    ids = torch.tensor([0, 17, 500, 10474])
    torch.testing.assert_close(model(p, vertex_ids=ids).vertices, model(p).vertices[:, ids], atol=1e-6, rtol=0)
    # one subset per body (pose correctives included: the fake file has them)
    assert model.posedirs is not None
    per_body = torch.tensor([[0, 17, 500, 10474], [3, 3, 9000, 42]])
    full = model(p).vertices
    expected = torch.stack([full[0, per_body[0]], full[1, per_body[1]]])
    torch.testing.assert_close(model(p, vertex_ids=per_body).vertices, expected, atol=1e-6, rtol=0)


def test_gender_and_environment(fake_dir, monkeypatch):
    female = load_smplx_model(fake_dir, gender="female")
    neutral = load_smplx_model(fake_dir)
    assert not torch.equal(female.v_template, neutral.v_template)
    monkeypatch.setenv("CHAIRS_GEN_SMPLX_DIR", str(fake_dir))
    assert torch.equal(load_smplx_model(None).v_template, neutral.v_template)
    with pytest.raises(ChairsGenError, match="SMPLX_MALE.npz"):
        load_smplx_model(fake_dir, gender="male")


def test_wrong_files(tmp_path):
    np.savez(tmp_path / "SMPLX_NEUTRAL.npz", v_template=np.zeros((10, 3)))
    with pytest.raises(ChairsGenError, match="missing"):
        load_smplx_model(tmp_path)
    with pytest.raises(ChairsGenError, match="no SMPL-X model file"):
        load_smplx_model(tmp_path / "nowhere")
