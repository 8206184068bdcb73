"""BodyParams: validation, axis-angle / 6D conversions, `.npz` files (SMPL-X and AMASS keys)."""

import numpy as np
import pytest
import torch

from chairs_gen.body.params import BodyParams, BodyParamsError
from chairs_gen.body.tokens import BodyTokenizer, TokenizerConfig
from conftest import axis_rotation


def random_params(batch=4, seed=0, hands=True):
    g = np.random.default_rng(seed)
    return BodyParams.from_axis_angle(
        g.normal(size=(batch, 3)), g.normal(scale=0.5, size=(batch, 3)), g.normal(scale=0.4, size=(batch, 63)),
        g.normal(scale=0.3, size=(batch, 45)) if hands else None, g.normal(scale=0.3, size=(batch, 45)) if hands else None,
        g.normal(size=(batch, 10)))


def test_axis_angle_matches_rodrigues():
    axis = np.array([0.2, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    p = BodyParams.from_axis_angle(np.zeros((1, 3)), (axis * 1.1)[None], np.zeros((1, 63)))
    np.testing.assert_allclose(p.global_orient[0].numpy(), axis_rotation(axis, 1.1), atol=1e-6)
    assert torch.equal(p.left_hand_pose, torch.eye(3).expand(1, 15, 3, 3))  # missing hands are flat


def test_validation_errors():
    p = BodyParams.identity(2)
    with pytest.raises(BodyParamsError, match="body_pose must have shape"):
        BodyParams(p.transl, p.global_orient, p.body_pose[:, :20], p.left_hand_pose, p.right_hand_pose, p.betas)
    with pytest.raises(BodyParamsError, match="NaN"):
        BodyParams(p.transl * float("nan"), p.global_orient, p.body_pose, p.left_hand_pose, p.right_hand_pose, p.betas)
    with pytest.raises(BodyParamsError, match="batch"):
        BodyParams(p.transl[:1], p.global_orient, p.body_pose, p.left_hand_pose, p.right_hand_pose, p.betas)


def test_npz_round_trip_with_standard_keys(tmp_path):
    p = random_params()
    p.save(tmp_path / "p.npz", scores=np.arange(4.0))
    with np.load(tmp_path / "p.npz") as data:
        assert data["body_pose"].shape == (4, 63) and data["global_orient"].shape == (4, 3)
        assert data["left_hand_pose"].shape == (4, 45) and data["betas"].shape == (4, 10)
    q = BodyParams.load(tmp_path / "p.npz", extra_keys={"scores"})
    for name in ("global_orient", "body_pose", "left_hand_pose", "transl", "betas"):
        torch.testing.assert_close(getattr(q, name), getattr(p, name), atol=1e-5, rtol=0)


def test_amass_style_file(tmp_path):
    g = np.random.default_rng(1)
    poses = g.normal(scale=0.3, size=(5, 165))
    np.savez(tmp_path / "amass.npz", poses=poses, trans=g.normal(size=(5, 3)), betas=g.normal(size=16),
             gender=np.array("female"), mocap_frame_rate=np.array(120.0))
    q = BodyParams.load(tmp_path / "amass.npz")
    assert q.batch_size == 5 and q.betas.shape == (5, 10)
    ref = BodyParams.from_axis_angle(np.zeros((5, 3)), poses[:, :3], poses[:, 3:66], poses[:, 75:120], poses[:, 120:165])
    torch.testing.assert_close(q.body_pose, ref.body_pose)
    torch.testing.assert_close(q.right_hand_pose, ref.right_hand_pose)


@pytest.mark.parametrize("arrays, message", [
    ({"transl": np.zeros((2, 3)), "global_orient": np.zeros((2, 3))}, "missing keys body_pose"),
    ({"transl": np.zeros((2, 3)), "global_orient": np.zeros((2, 3)), "body_pose": np.zeros((2, 60))}, "body_pose must have shape"),
    ({"transl": np.zeros((2, 3)), "global_orient": np.zeros((2, 3)), "body_pose": np.zeros((2, 63)), "foo": np.zeros(1)}, "unknown keys foo"),
    ({"transl": np.full((2, 3), np.nan), "global_orient": np.zeros((2, 3)), "body_pose": np.zeros((2, 63))}, "NaN"),
])
def test_bad_files(tmp_path, arrays, message):
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(BodyParamsError, match=message):
        BodyParams.load(tmp_path / "bad.npz")


def test_pickled_file_is_refused(tmp_path):
    np.savez(tmp_path / "pickled.npz", transl=np.array([{"a": 1}], dtype=object))
    with pytest.raises(BodyParamsError, match="pickled"):
        BodyParams.load(tmp_path / "pickled.npz")


@pytest.mark.parametrize("layout", ["per_joint", "flat"])
@pytest.mark.parametrize("hands", [False, True])
def test_tokenizer_round_trip_and_statistics(layout, hands, tmp_path):
    p = random_params(64, seed=2, hands=hands)
    tok = BodyTokenizer(TokenizerConfig(layout, hands)).fit(p)
    tokens = tok.encode(p)
    expected_tokens = (22 + (30 if hands else 0) + 2) if layout == "per_joint" else 1
    assert tokens.shape[:2] == (64, expected_tokens)
    valid = tok.valid.expand_as(tokens)
    # normalised on the fitted data: zero mean, unit std on the valid entries, zeros elsewhere
    assert tokens[valid].reshape(64, -1).mean(0).abs().max() < 1e-4
    assert (tokens.std(0)[tok.valid] - 1).abs().max() < 1e-3
    assert (tokens[~valid] == 0).all()
    back = BodyTokenizer.from_state(__import__("json").loads(__import__("json").dumps(tok.state()))).decode(tokens)
    for name in ("transl", "global_orient", "body_pose", "betas") + (("left_hand_pose", "right_hand_pose") if hands else ()):
        torch.testing.assert_close(getattr(back, name), getattr(p, name), atol=1e-5, rtol=0)
    if layout == "per_joint":
        assert tok.token_types.tolist()[-2:] == [1, 2]


def test_decode_accepts_any_network_output():
    tok = BodyTokenizer()
    p = tok.decode(torch.randn(3, tok.num_tokens, tok.token_dim))
    r = p.body_pose
    torch.testing.assert_close(r @ r.transpose(-1, -2), torch.eye(3).expand_as(r), atol=1e-5, rtol=0)
    assert torch.allclose(torch.linalg.det(r), torch.ones(()), atol=1e-5)


def test_weighted_mean_of_bodies():
    params = random_params(batch=3, seed=4)
    # one-hot rows: the bodies themselves, in the rows' order
    picked = params.weighted_mean(torch.eye(3)[[2, 0]])
    for name in ("transl", "global_orient", "body_pose", "right_hand_pose", "betas"):
        torch.testing.assert_close(getattr(picked, name), getattr(params, name)[[2, 0]], atol=1e-5, rtol=0)
    # two bodies turned by +a and -a about one axis at every joint, shifted by +d and -d: their
    # even mean is the body between them
    middle = random_params(batch=1, seed=5)
    turn = torch.tensor(axis_rotation([0.3, -0.2, 0.9], 0.4), dtype=torch.float32)
    shift = torch.tensor([[0.1, -0.2, 0.05]])
    pair = BodyParams.cat([BodyParams(middle.transl + shift, middle.global_orient @ turn, middle.body_pose @ turn,
                                      middle.left_hand_pose @ turn, middle.right_hand_pose @ turn, middle.betas + 1),
                           BodyParams(middle.transl - shift, middle.global_orient @ turn.T, middle.body_pose @ turn.T,
                                      middle.left_hand_pose @ turn.T, middle.right_hand_pose @ turn.T, middle.betas - 1)])
    mean = pair.weighted_mean(torch.tensor([[0.5, 0.5]]))
    for name in ("transl", "global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "betas"):
        torch.testing.assert_close(getattr(mean, name), getattr(middle, name), atol=1e-5, rtol=0)


def test_with_rows_replaces_the_masked_bodies_in_order():
    params, other = random_params(batch=4, seed=6), random_params(batch=2, seed=7)
    mixed = params.with_rows(torch.tensor([False, True, False, True]), other)
    for name in ("transl", "body_pose", "betas"):
        torch.testing.assert_close(getattr(mixed, name)[[0, 2]], getattr(params, name)[[0, 2]])
        torch.testing.assert_close(getattr(mixed, name)[[1, 3]], getattr(other, name))
    assert torch.equal(params.with_rows(torch.zeros(4, dtype=torch.bool), other[:0]).transl, params.transl)


def test_a_saved_batch_poses_in_the_smplx_package_as_is(tmp_path):
    """`smplx.create(...)(**file)`: the package's model is built for one body and needs every key
    (the face's too) per body to pose a batch; the saved file has them, neutral."""
    import smplx

    from conftest import write_fake_smplx

    write_fake_smplx(tmp_path / "models" / "smplx" / "SMPLX_NEUTRAL.npz")
    p = random_params()
    p.save(tmp_path / "p.npz")
    with np.load(tmp_path / "p.npz") as data:
        arrays = {k: torch.as_tensor(data[k]) for k in data.files}
    assert all(not arrays[k].any() for k in ("jaw_pose", "leye_pose", "reye_pose", "expression"))
    model = smplx.create(str(tmp_path / "models"), model_type="smplx", gender="neutral", use_pca=False, ext="npz",
                         num_betas=10, flat_hand_mean=True)
    out = model(**arrays)
    assert out.vertices.shape == (4, 10475, 3) and out.joints.shape[0] == 4
    q = BodyParams.load(tmp_path / "p.npz")  # the face's keys are read and left out
    torch.testing.assert_close(q.body_pose, p.body_pose, atol=1e-5, rtol=0)
