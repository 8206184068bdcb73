"""`chairs-gen body ...` as a user runs it, including bad input."""

import json

import numpy as np
import pytest

from conftest import run_cli, sitting_params, write_fake_smplx
from test_bad_input import assert_clean_error


@pytest.mark.parametrize("words", [["body"], ["body", "build"], ["body", "info"], ["body", "view"]])
def test_help(words):
    result = run_cli(*words, "--help")
    assert result.returncode == 0 and "usage: chairs-gen" in result.stdout


def test_build_and_info(open_body):
    result = run_cli("body", "build", "--quiet")
    assert result.returncode == 0 and "open body" in result.stdout
    info = json.loads(run_cli("body", "info", "--json").stdout)
    assert info["vertices"] == open_body.num_vertices and len(info["joints"]) == 55
    assert 1.5 < info["stature_m"] < 1.9


def test_info_of_smplx_files(tmp_path):
    write_fake_smplx(tmp_path / "SMPLX_FEMALE.npz")
    info = json.loads(run_cli("body", "info", "--body", f"smplx:{tmp_path}:female", "--json").stdout)
    assert info["vertices"] == 10475 and info["pose_correctives"] is True and info["gender"] == "female"


def test_view_writes_a_recording(open_body, tmp_path):
    from chairs_gen.objects.procedural import generate_object

    params = sitting_params(open_body, generate_object("stool", 0), batch=2)
    params.save(tmp_path / "sit.npz")
    result = run_cli("body", "view", str(tmp_path / "sit.npz"), "--rrd", str(tmp_path / "sit.rrd"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "sit.rrd").stat().st_size > 10000
    # the samples file `sample` writes (its scores and metadata beside the SMPL-X keys) is bodies too
    params.save(tmp_path / "samples.npz", score_contact=np.ones(2), metadata=np.array("{}"))
    result = run_cli("body", "view", str(tmp_path / "samples.npz"), "--rrd", str(tmp_path / "samples.rrd"))
    assert result.returncode == 0 and "(2 bodies)" in result.stdout, result.stderr


@pytest.mark.parametrize("case", ["missing keys", "wrong shape", "nan", "unknown key", "no file"])
def test_bad_params_files(tmp_path, case):
    arrays = {"transl": np.zeros((1, 3)), "global_orient": np.zeros((1, 3)), "body_pose": np.zeros((1, 63))}
    if case == "missing keys":
        del arrays["body_pose"]
    elif case == "wrong shape":
        arrays["body_pose"] = np.zeros((1, 62))
    elif case == "nan":
        arrays["transl"][0, 0] = np.nan
    elif case == "unknown key":
        arrays["velocity"] = np.zeros(3)
    path = tmp_path / "p.npz"
    if case != "no file":
        np.savez(path, **arrays)
    out = tmp_path / "out.rrd"
    assert_clean_error(run_cli("body", "view", str(path), "--rrd", str(out)), str(path))
    assert not out.exists()


@pytest.mark.parametrize("spec, message", [
    ("smplx:/nowhere/at/all", "no SMPL-X model file"),
    ("mannequin", "unknown body"),
])
def test_bad_body_specs(spec, message):
    assert_clean_error(run_cli("body", "info", "--body", spec), message)


def test_wrong_model_file(tmp_path):
    np.savez(tmp_path / "SMPLX_NEUTRAL.npz", something=np.zeros(3))
    assert_clean_error(run_cli("body", "info", "--body", f"smplx:{tmp_path}"), "not an SMPL-X model file")
