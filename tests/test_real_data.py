"""CHAIRS and COUCH conversion, on tiny releases written in their exact layouts (tests/real_layouts.py)."""

from __future__ import annotations

import math
import os
import pickle

import numpy as np
import pytest
import torch

from conftest import run_cli, write_fake_smplx
from real_layouts import PELVIS_ABOVE_SEAT, SEAT_HALF_THICKNESS, write_chairs_release, write_couch_release

from chairs_gen.body.load import load_body_model
from chairs_gen.body.params import BodyParams
from chairs_gen.data import PreparedDataset, read_manifest
from chairs_gen.data.prepare import prepare_dataset
from chairs_gen.errors import ChairsGenError
from chairs_gen.files import load_npz
from chairs_gen.objects import load_object


@pytest.fixture(scope="module")
def body_spec(tmp_path_factory):
    folder = tmp_path_factory.mktemp("smplx")
    write_fake_smplx(folder / "smplx" / "SMPLX_MALE.npz")
    return f"smplx:{folder}:male"


@pytest.fixture(scope="module")
def body(body_spec):
    return load_body_model(body_spec)


def rest_pelvis(body):
    return lambda betas: body.rest_joints(torch.as_tensor(betas, dtype=torch.float32))[:, 0].double().numpy()


def shard_bodies(directory, object_id):
    shard = load_npz(directory / "shards" / f"{object_id}.npz")
    hands = [shard.get("left_hand_pose"), shard.get("right_hand_pose")]
    return shard, BodyParams.from_axis_angle(shard["transl"], shard["global_orient"], shard["body_pose"], *hands,
                                             betas=shard["betas"])


def facing_and_up(params: BodyParams) -> tuple[torch.Tensor, torch.Tensor]:
    """SMPL-X's native forward (+Z) and up (+Y) of the root, in the frame the parameters are in."""
    return params.global_orient[:, :, 2], params.global_orient[:, :, 1]


# ----------------------------------------------------------------------------- CHAIRS
@pytest.fixture(scope="module")
def chairs(tmp_path_factory, body):
    root = tmp_path_factory.mktemp("chairs_release")
    truth = write_chairs_release(root, rest_pelvis(body))
    out = tmp_path_factory.mktemp("chairs_prepared") / "chairs"
    manifest = prepare_dataset("chairs", root, out, body)
    return root, out, truth, manifest


def test_chairs_joint_values_are_recovered_from_part_poses(chairs):
    _, out, truth, manifest = chairs
    entry = {e["id"]: e for e in manifest["objects"]}
    assert entry["chairs_007"]["joints"] == ["chair_back_revolute", "chair_base_prismatic"]
    assert entry["chairs_012"]["joints"] == [] and not entry["chairs_012"]["articulated"]
    shard, _ = shard_bodies(out, "chairs_007")
    np.testing.assert_allclose(shard["joint_values"][:, 0], truth.recline[7], atol=1e-4)  # the known recline
    np.testing.assert_allclose(shard["joint_values"][:, 1], truth.lift[7], atol=1e-5)


def test_chairs_back_mesh_reclines_by_the_recovered_angle(chairs):
    """Independent of the joint bookkeeping: the posed back's long edge leans back from vertical
    by the recline the fixture was made with, and the left armrest is on the person's left (+Y)."""
    _, out, truth, _ = chairs
    obj = load_object(out / "objects" / "chairs_007")
    shard, _ = shard_bodies(out, "chairs_007")
    for state, recline in zip(shard["joint_values"], truth.recline[7]):
        meshes = dict(zip(obj.part_names, obj.posed_meshes(torch.as_tensor(state))))
        back = np.asarray(meshes["chair_back"].vertices)
        # the back box's 4 lowest and 4 highest corners: the mean edge vector runs bottom -> top
        order = np.argsort(back @ np.array([-math.sin(recline), 0, math.cos(recline)]))
        edge = back[order[4:]].mean(0) - back[order[:4]].mean(0)
        assert math.atan2(-edge[0], edge[2]) == pytest.approx(recline, abs=1e-4)  # leaning back = towards -X
        assert meshes["chair_arm_left"].centroid[1] > 0.2


def test_chairs_bodies_land_on_the_seat_in_the_canonical_frame(chairs, body):
    _, out, truth, _ = chairs
    for object_id in (7, 12):
        shard, params = shard_bodies(out, f"chairs_{object_id:03d}")
        with torch.no_grad():
            pelvis = body(params).joints[:, 0].double().numpy()
        # the fixture seats the pelvis 10 cm above the seat top, over the seat centre; the lift
        # (negative: the base slides down from the seat) raises the seat above the floor
        seat_top = truth.seat_height_rest - truth.lift[object_id] + SEAT_HALF_THICKNESS
        np.testing.assert_allclose(pelvis[:, 2], seat_top + PELVIS_ABOVE_SEAT, atol=1e-4)
        np.testing.assert_allclose(pelvis[:, :2], 0.0, atol=1e-4)
        forward, up = facing_and_up(params)
        np.testing.assert_allclose(forward.numpy(), np.tile([1.0, 0, 0], (len(pelvis), 1)), atol=1e-5)
        np.testing.assert_allclose(up.numpy(), np.tile([0, 0, 1.0], (len(pelvis), 1)), atol=1e-5)
        obj = load_object(out / "objects" / f"chairs_{object_id:03d}")
        seat_heights = [obj.seat_height(torch.as_tensor(s)) for s in shard["joint_values"]]
        np.testing.assert_allclose(seat_heights, seat_top, atol=2e-3)  # the object agrees (by ray)


def test_chairs_manifest_splits_and_loader(chairs):
    _, out, _, manifest = chairs
    assert read_manifest(out) == manifest
    assert manifest["recipe"] == "chairs" and manifest["provenance"]["rows"] == 9
    assert sorted(s["split"] for s in manifest["shards"]) == sorted(e["split"] for e in manifest["objects"])
    assert sum(manifest["counts"].values()) == 9
    split = next(e["split"] for e in manifest["objects"] if e["id"] == "chairs_007")
    sample = PreparedDataset(out, split, num_points=256)[0]
    assert sample["dataset"] == "chairs" and sample["object_id"] == "chairs_007"
    shard, _ = shard_bodies(out, "chairs_007")
    np.testing.assert_allclose(sample["joint_values"][:2].numpy(), shard["joint_values"][0], atol=1e-6)
    assert sample["joint_mask"].sum() == 2
    assert load_npz(out / "shards" / "chairs_007.npz")["source"][0].endswith(".jpg")


def test_chairs_third_party_meta_indexing_gives_the_same_dataset(tmp_path, body, chairs):
    root = tmp_path / "release"
    write_chairs_release(root, rest_pelvis(body), meta_style="third_party")
    prepare_dataset("chairs", root, tmp_path / "out", body)
    ours, _ = shard_bodies(tmp_path / "out", "chairs_007")
    reference, _ = shard_bodies(chairs[1], "chairs_007")
    for key in ("transl", "global_orient", "joint_values"):
        np.testing.assert_allclose(ours[key], reference[key], atol=1e-6)


def _break(root, what):
    data = root / "DATA_FOLDER"
    if what == "missing":
        os.remove(data / "human_pose.npy")
    elif what == "shape":
        np.save(data / "human_pose.npy", np.zeros((9, 60)))
    elif what == "nan":
        pose = np.load(data / "human_pose.npy")
        pose[3, 5] = np.nan
        np.save(data / "human_pose.npy", pose)
    elif what == "pickle":
        class Evil:
            def __reduce__(self):
                return (os.system, ("echo pwned",))

        with open(root / "AHOI_ROOT" / "Metas" / "object_meta.pkl", "wb") as f:
            pickle.dump({7: {"init_shift": Evil(), "part_transform": np.zeros((7, 5))}}, f)
    elif what == "object_npy":
        np.save(data / "object_id.npy", np.array([Evil2()] * 9, dtype=object), allow_pickle=True)


class Evil2:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


@pytest.mark.parametrize("what, message", [
    ("missing", "missing human_pose.npy"), ("shape", "expected (63,)"), ("nan", "NaN/inf"),
    ("pickle", "refused to unpickle"), ("object_npy", "refused to unpickle"),
])
def test_chairs_malformed_release_is_a_one_line_error(tmp_path, body, body_spec, what, message):
    root = tmp_path / "release"
    write_chairs_release(root, rest_pelvis(body))
    _break(root, what)
    out = tmp_path / "out"
    result = run_cli("data", "prepare", "chairs", "--root", str(root), "--out", str(out), "--body", body_spec, "--quiet")
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".out*"))  # nothing half-written


def test_chairs_bad_rows_can_be_skipped(tmp_path, body):
    root = tmp_path / "release"
    write_chairs_release(root, rest_pelvis(body))
    _break(root, "nan")
    manifest = prepare_dataset("chairs", root, tmp_path / "out", body, skip_bad_rows=True)
    assert manifest["provenance"]["skipped_rows"] == 1 and sum(manifest["counts"].values()) == 8


# ----------------------------------------------------------------------------- COUCH
@pytest.fixture(scope="module")
def couch(tmp_path_factory, body):
    root = tmp_path_factory.mktemp("couch_release")
    truth = write_couch_release(root, rest_pelvis(body), stride=2)
    out = tmp_path_factory.mktemp("couch_prepared") / "couch"
    manifest = prepare_dataset("couch", root, out, body, alignment=str(root / "alignment.json"), stride=2)
    return root, out, truth, manifest


def test_couch_bodies_sit_on_the_scan_in_the_canonical_frame(couch, body):
    _, out, truth, manifest = couch
    for object_id in ("couch_chair1", "couch_sofa"):
        obj = load_object(out / "objects" / object_id)
        low, high = obj.bounds()
        assert high[0] - low[0] == pytest.approx(truth.seat_depth + 0.05, abs=1e-4)  # front turned to +X: seat + back
        shard, params = shard_bodies(out, object_id)
        with torch.no_grad():
            pelvis = body(params).joints[:, 0].double().numpy()
        seat_centre_x = high[0] - truth.seat_depth / 2
        assert seat_centre_x == pytest.approx(0.0, abs=2e-3)  # the origin under the seat's centre, not the back's
        np.testing.assert_allclose(pelvis, np.tile([seat_centre_x, 0.0, truth.seat_top + truth.pelvis_above_seat],
                                                   (len(pelvis), 1)), atol=1e-4)
        forward, up = facing_and_up(params)
        np.testing.assert_allclose(up.numpy(), np.tile([0, 0, 1.0], (len(pelvis), 1)), atol=1e-5)
        yaw = torch.atan2(forward[:, 1], forward[:, 0]).abs().numpy()
        np.testing.assert_allclose(yaw, 0.17, atol=1e-4)  # the fixture's +-0.17 rad around the front


def test_couch_sequences_hands_splits_and_labels(couch):
    root, out, truth, manifest = couch
    by_object = {s["object_id"]: s for s in manifest["shards"]}
    assert by_object["couch_chair1"]["count"] == truth.frames["session1_subject1_chair1_sit01"]  # `_m` skipped
    assert by_object["couch_chair1"]["split"] == "train" and by_object["couch_sofa"]["split"] == "test"
    chair, _ = shard_bodies(out, "couch_chair1")
    source = np.load(next(root.rglob("session1_subject1_chair1_sit01_full.npz")))
    np.testing.assert_allclose(chair["left_hand_pose"], source["pose"][::2, 66:111], atol=1e-6)
    np.testing.assert_allclose(chair["body_pose"], source["pose"][::2, 3:66], atol=1e-6)
    sofa, _ = shard_bodies(out, "couch_sofa")
    assert np.all(sofa["right_hand_pose"] == 0)  # SMPL (72) poses: flat hands
    assert set(chair["program"]) == {"sit"} and set(sofa["program"]) == {"lie"}


def test_couch_needs_the_scan_alignment(tmp_path, body, body_spec):
    root = tmp_path / "release"
    write_couch_release(root, rest_pelvis(body))
    result = run_cli("data", "prepare", "couch", "--root", str(root), "--out", str(tmp_path / "out"),
                     "--body", body_spec, "--quiet")
    assert result.returncode == 2 and "--alignment" in result.stderr
    assert not (tmp_path / "out").exists()


def test_couch_alignment_from_the_official_python_file(tmp_path, body, couch):
    """The official visualize_utils.py keeps the alignment in a dict of np.array calls; it is
    read with ast (never executed) and gives the same dataset as the JSON."""
    root = couch[0]
    alignment = __import__("json").loads((root / "alignment.json").read_text())
    text = "import numpy as np\nimport os\nos.system('echo pwned')\nall_objects_static_params = {\n"
    for session, subjects in alignment.items():
        text += f"    '{session}': {{\n"
        for subject, chairs in subjects.items():
            text += f"        '{subject}': {{\n"
            for chair, values in chairs.items():
                text += (f"            '{chair}': {{'trans': np.array({values['trans']}, dtype=np.float32),\n"
                         f"                         'angle': np.array({values['angle']}, dtype=np.float32)}},\n")
            text += "        },\n"
        text += "    },\n"
    (tmp_path / "visualize_utils.py").write_text(text + "}\n")
    prepare_dataset("couch", root, tmp_path / "out", body, alignment=str(tmp_path / "visualize_utils.py"), stride=2)
    ours, _ = shard_bodies(tmp_path / "out", "couch_chair1")
    reference, _ = shard_bodies(couch[1], "couch_chair1")
    np.testing.assert_allclose(ours["transl"], reference["transl"], atol=1e-5)  # float32 angles in the file
    np.testing.assert_allclose(ours["global_orient"], reference["global_orient"], atol=1e-5)


def test_couch_refuses_unsafe_betas(tmp_path, body):
    root = tmp_path / "release"
    write_couch_release(root, rest_pelvis(body))
    with open(root / "betas" / "subject1.pkl", "wb") as f:
        pickle.dump({"beta": Evil2()}, f)
    with pytest.raises(ChairsGenError, match="refused to unpickle"):
        prepare_dataset("couch", root, tmp_path / "out", body, alignment=str(root / "alignment.json"))
    assert not (tmp_path / "out").exists()


def test_a_chairs_object_folder_loads_as_the_prepared_object(chairs, tmp_path):
    """`AHOI_ROOT/Meshes_wt/<id>` of a release is an object on its own: the one `data prepare`
    writes (its joints' ranges from the release's DATA_FOLDER), at every state; without the
    DATA_FOLDER its joints keep only their padding, with a warning."""
    import shutil

    from chairs_gen.data.chairs import PRISMATIC_PAD, load_chairs_object

    root, out, _, _ = chairs
    folder = root / "AHOI_ROOT" / "Meshes_wt" / "7"
    loaded, prepared = load_chairs_object(folder), load_object(out / "objects" / "chairs_007")
    assert loaded.joint_names == prepared.joint_names
    torch.testing.assert_close(loaded.lower, prepared.lower)
    torch.testing.assert_close(loaded.upper, prepared.upper)
    for state in (prepared.default_state, prepared.upper):
        for a, b in zip(loaded.posed_meshes(state), prepared.posed_meshes(state)):
            np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-5)
    info = run_cli("objects", "info", str(folder), "--json")
    assert info.returncode == 0, info.stderr
    assert __import__("json").loads(info.stdout)["name"] == "chairs_007"
    alone = tmp_path / "release"
    shutil.copytree(root / "AHOI_ROOT", alone / "AHOI_ROOT")
    with pytest.warns(UserWarning, match="its joints' ranges are unknown"):
        bare = load_chairs_object(alone / "AHOI_ROOT" / "Meshes_wt" / "7")
    lift = bare.joint_names.index("chair_base_prismatic")
    assert float(bare.upper[lift]) == pytest.approx(PRISMATIC_PAD) and float(bare.lower[lift]) == pytest.approx(-PRISMATIC_PAD)
    missing = run_cli("objects", "info", str(alone / "AHOI_ROOT" / "Meshes_wt" / "99"))
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1


def test_couch_front_is_where_the_seated_subjects_face():
    """Frames of a subject walking up to the chair (standing, facing it: the other way) do not turn
    the front; a mean over every frame would."""
    from scipy.spatial.transform import Rotation

    from chairs_gen.data.couch import seated_heading

    def facing(yaw, count):  # SMPL's root facing +Z turned about +Y (Y up)
        return Rotation.from_rotvec(np.tile([0.0, yaw, 0.0], (count, 1))).as_matrix()

    root = np.concatenate([facing(0.3, 10), facing(0.3 + math.pi, 30)])  # 10 seated frames, 30 approaching
    height = np.concatenate([np.full(10, 0.5), np.full(30, 0.95)])
    assert seated_heading(root, height) == pytest.approx(0.3, abs=1e-9)
    everything = np.arctan2(root[:, 0, 2], root[:, 2, 2])
    assert abs(math.atan2(np.sin(everything).mean(), np.cos(everything).mean()) - 0.3) > 3  # the old mean: backwards
