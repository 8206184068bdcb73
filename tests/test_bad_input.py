"""Every bad input: one line naming the file and the problem, exit code 2, no traceback, no output."""

import numpy as np
import pytest
import trimesh

from conftest import run_cli, write_urdf

SEAT = '<link name="seat"><visual><geometry><box size="0.5 0.5 0.05"/></geometry></visual></link>'
BACK = '<link name="back"><visual><geometry><box size="0.05 0.5 0.5"/></geometry></visual></link>'


def joint(name, parent, child, kind="fixed", extra=""):
    return f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>{extra}</joint>'


def assert_clean_error(result, *fragments):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def bad_urdfs(tmp_path):
    yield "malformed", tmp_path / "bad.urdf", "malformed URDF XML"
    (tmp_path / "bad.urdf").write_text("<robot name='x'><link name='seat'></robot")
    yield from ()


CASES = {
    "malformed XML": ("<link name='seat'><visual>", "malformed URDF XML"),
    "missing mesh": ('<link name="seat"><visual><geometry><mesh filename="meshes/nope.obj"/></geometry></visual></link>',
                     "nope.obj' not found"),
    "cycle": (SEAT + BACK + joint("a", "seat", "back") + joint("b", "back", "seat"), "cycle"),
    "several roots": (SEAT + BACK, "several roots"),
    "floating joint": (SEAT + BACK + joint("a", "seat", "back", "floating"), "floating"),
    "planar joint": (SEAT + BACK + joint("a", "seat", "back", "planar"), "planar"),
    "millimetres": ('<link name="seat"><visual><geometry><box size="500 500 450"/></geometry></visual></link>',
                    "--scale 0.001"),
    "centimetres": ('<link name="seat"><visual><geometry><box size="50 50 45"/></geometry></visual></link>',
                    "--scale 0.01"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_urdf(tmp_path, case):
    body, message = CASES[case]
    path = tmp_path / "chair.urdf"
    if case == "malformed XML":
        path.write_text(f"<robot name='x'>{body}</robot")
    else:
        write_urdf(path, body)
    out = tmp_path / "out.rrd"
    result = run_cli("objects", "view", str(path), "--rrd", str(out))
    assert_clean_error(result, str(path), message)
    assert not out.exists() and not list(tmp_path.glob(".out.rrd*"))


def test_mesh_with_nan_vertices(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    assert_clean_error(run_cli("objects", "info", str(path)), str(path), "NaN")


def test_mesh_without_faces(tmp_path):
    path = tmp_path / "points.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((10, 3))).export(path)
    assert_clean_error(run_cli("objects", "info", str(path)), str(path))


def test_unknown_state_joint_lists_valid_names(tmp_path):
    from chairs_gen.objects.procedural import generate_object, write_object

    folder = write_object(generate_object("office_chair", 0), tmp_path)
    result = run_cli("objects", "info", str(folder), "--state", "tilt=0.2")
    assert_clean_error(result, "unknown joint 'tilt'", "valid joints: seat_lift, seat_swivel, back_recline")
    result = run_cli("objects", "view", str(folder), "--rrd", str(tmp_path / "x.rrd"), "--sweep", "tilt")
    assert_clean_error(result, "unknown joint 'tilt'")
    assert not (tmp_path / "x.rrd").exists()
    assert_clean_error(run_cli("objects", "info", str(folder), "--state", "seat_lift"), "NAME=VALUE")


def test_out_of_limit_state_is_clamped_with_a_warning(tmp_path):
    from chairs_gen.objects.procedural import generate_object, write_object

    folder = write_object(generate_object("office_chair", 0), tmp_path)
    result = run_cli("objects", "info", str(folder), "--state", "back_recline=9", "--json")
    assert result.returncode == 0
    assert "warning:" in result.stderr and "clamped" in result.stderr
    assert "Traceback" not in result.stderr


def test_non_watertight_mesh_is_accepted_with_a_warning(tmp_path):
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.45))
    box.update_faces(np.arange(len(box.faces)) > 1)
    box.export(tmp_path / "open.obj")
    result = run_cli("objects", "info", str(tmp_path / "open.obj"))
    assert result.returncode == 0 and "not watertight" in result.stderr


def test_unsupported_and_missing_files(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    assert_clean_error(run_cli("objects", "info", str(tmp_path / "notes.txt")), "unsupported object file")
    assert_clean_error(run_cli("objects", "info", str(tmp_path / "nothing.urdf")), "no such file")


def test_evaluate_options_cannot_override_what_a_variant_sets(tmp_path):
    from chairs_gen.errors import ChairsGenError
    from chairs_gen.eval.evaluate import evaluate

    for options in ({"sampling_options": {"guidance": False}}, {"filter_options": {"filter": True}}):
        with pytest.raises(ChairsGenError, match="what the variants set"):
            evaluate(tmp_path / "no_checkpoint", tmp_path / "no_data", **options)


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "warm"])
@pytest.mark.parametrize("option", ["--temperature", "--translation-temperature"])
def test_a_bad_temperature_is_a_one_line_error(option, value):
    result = run_cli("sample", "--object", "anything", option, value)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"{option}: must be a finite number > 0, got {value}" in result.stderr


@pytest.mark.parametrize("command, message", [
    (["sample", "--object", "x", "--scale", "nan"], "--scale: must be a finite number > 0, got nan"),
    (["sample", "--object", "x", "--scale", "0"], "--scale: must be a finite number > 0, got 0"),
    (["objects", "info", "x", "--scale", "-1"], "--scale: must be a finite number > 0, got -1"),
    (["objects", "generate", "--out", "o", "--n", "1", "--seed", "-5"], "--seed: must be 0 or more, got -5"),
    (["sample", "--object", "x", "--max-penetration", "-1"], "--max-penetration: must be a finite number >= 0"),
    (["sample", "--object", "x", "--max-contact", "nan"], "--max-contact: must be a finite number >= 0"),
    (["sample", "--object", "x", "--cfg-scale", "inf"], "--cfg-scale: must be a finite number, got inf"),
    (["sample", "--object", "x", "--guidance-scale", "nan"], "--guidance-scale: must be a finite number >= 0"),
    (["sample", "--object", "x", "--oversample", "0.5"], "--oversample: must be a finite number >= 1, got 0.5"),
    (["sample", "--object", "x", "--max-rounds", "0"], "--max-rounds: must be positive, got 0"),
    (["evaluate", "--checkpoint", "c", "--data", "d", "--prior-weight", "-0.5"],
     "--prior-weight: must be a finite number >= 0, got -0.5"),
    (["body", "view", "p.npz", "--rrd", "x.rrd", "--spacing", "nan"], "--spacing: must be a finite number, got nan"),
])
def test_bad_numbers_are_argument_errors(command, message, capsys):
    from chairs_gen.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(command)
    error = capsys.readouterr().err
    assert exit_info.value.code == 2 and message in error
    assert len(error.strip().splitlines()) == 1, error  # not argparse's usage first


@pytest.mark.parametrize("command, message", [
    (["samplx"], "chairs-gen: error: argument COMMAND: invalid choice: 'samplx'"),
    (["sample", "--object", "x", "--sampler", "euler"], "chairs-gen sample: error: argument --sampler: invalid choice"),
    (["sample"], "chairs-gen sample: error: the following arguments are required: --object"),
    (["data", "info"], "chairs-gen data info: error: the following arguments are required: dir"),
    (["sample", "--object", "x", "--bogus"], "chairs-gen: error: unrecognized arguments: --bogus"),
])
def test_argument_errors_are_one_line(command, message, capsys):
    from chairs_gen.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(command)
    error = capsys.readouterr().err
    assert exit_info.value.code == 2 and error.startswith(message), error
    assert len(error.strip().splitlines()) == 1, error


def test_sample_settings_refuse_what_the_cli_refuses():
    from chairs_gen.errors import ChairsGenError
    from chairs_gen.sampling import SampleSettings

    refused = [({"max_penetration": -0.01}, "--max-penetration"), ({"max_contact": float("nan")}, "--max-contact"),
               ({"max_prior_score": float("inf")}, "--max-prior-score"), ({"cfg_scale": float("nan")}, "--cfg-scale"),
               ({"oversample": 0.5}, "--oversample"), ({"max_rounds": 0}, "--max-rounds"), ({"n": 0}, "--n")]
    for fields, message in refused:
        with pytest.raises(ChairsGenError, match=message):
            SampleSettings(**fields)
    # impossible thresholds are not invalid ones: the filter keeps the best and says so
    assert SampleSettings(max_penetration=0.0, max_contact=0.0).max_contact == 0.0


def test_outputs_that_cannot_be_written_fail_before_any_work(tmp_path, capsys):
    from chairs_gen.cli import main

    folder, file = tmp_path / "folder.npz", tmp_path / "file"
    folder.mkdir()
    file.write_text("x")
    # the object does not exist either: the output is checked first, before anything is loaded
    cases = [(["sample", "--object", "nope", "--out", str(folder)], "is a folder; give a file name"),
             (["sample", "--object", "nope", "--rrd", str(folder)], "is a folder; give a file name"),
             (["sample", "--object", "nope", "--out", str(file / "s.npz")], "is a file, not a folder"),
             (["view", "nope.npz", "--rrd", str(folder)], "is a folder; give a file name"),
             (["objects", "view", "nope", "--rrd", str(folder)], "is a folder; give a file name"),
             (["objects", "generate", "--out", str(file), "--n", "1"], "is a file; a folder goes here"),
             (["evaluate", "--checkpoint", "nope", "--data", "nope", "--json", str(folder)], "is a folder")]
    for command, message in cases:
        assert main(command) == 2, command
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (command, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "folder.npz"] and not any(folder.iterdir())


@pytest.mark.parametrize("case", ["missing", "random bytes", "truncated", "folder", "pickled"])
def test_view_of_a_file_that_is_not_samples(tmp_path, case, capsys):
    from chairs_gen.cli import main

    path = tmp_path / "s.npz"
    if case == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(2000))
    elif case == "truncated":
        np.savez(path, transl=np.zeros((1, 3)), body_pose=np.zeros((1, 63)))
        path.write_bytes(path.read_bytes()[:300])
    elif case == "folder":
        path.mkdir()
    elif case == "pickled":
        np.savez(path, transl=np.array([{"a": 1}], dtype=object))
    out = tmp_path / "v.rrd"
    assert main(["view", str(path), "--rrd", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "Traceback" not in err[0], err
    assert not out.exists()


def test_an_interrupt_is_one_line_and_leaves_nothing(tmp_path, monkeypatch, capsys):
    import chairs_gen.cli as cli
    from chairs_gen.files import atomic_path

    target = tmp_path / "out.npz"

    def interrupted(args):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_sample", interrupted)
    assert cli.main(["sample", "--object", "x", "--out", str(target)]) == 130
    assert capsys.readouterr().err.strip() == "chairs-gen: interrupted"
    assert list(tmp_path.iterdir()) == []


def test_written_files_get_the_usual_mode(tmp_path):
    import os

    from chairs_gen.files import write_json

    mask = os.umask(0o022)
    try:
        write_json(tmp_path / "a.json", {"a": 1})
    finally:
        os.umask(mask)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644  # not mkstemp's private 0600


def test_written_folders_get_the_usual_mode(tmp_path, monkeypatch):
    from chairs_gen import files

    monkeypatch.setattr(files, "_UMASK", 0o022)
    with files.atomic_directory(tmp_path / "dataset") as tmp:
        (tmp / "manifest.json").write_text("{}")
    assert (tmp_path / "dataset").stat().st_mode & 0o777 == 0o755  # not mkdtemp's private 0700
    assert (tmp_path / "dataset" / "manifest.json").read_text() == "{}"


def test_urdf_of_many_open_mesh_files_warns_once(tmp_path):
    """A PartNet-Mobility link is dozens of open OBJ pieces: one warning line names the link."""
    visuals = []
    for i in range(12):
        piece = trimesh.creation.box(extents=(0.1, 0.5, 0.45))
        piece.apply_translation([0.1 * i - 0.6, 0.0, 0.225])
        piece.update_faces(np.arange(len(piece.faces)) > 1)
        piece.export(tmp_path / f"original-{i}.obj")
        visuals.append(f'<visual><geometry><mesh filename="original-{i}.obj"/></geometry></visual>')
    (tmp_path / "mobility.urdf").write_text(f'<robot name="bench"><link name="base"/><link name="link_0">{"".join(visuals)}'
                                            '</link><joint name="joint_0" type="fixed"><parent link="base"/>'
                                            '<child link="link_0"/></joint></robot>')
    result = run_cli("objects", "info", str(tmp_path / "mobility.urdf"))
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "not watertight" in line]
    assert len(warnings) == 1 and "link link_0 is not watertight" in warnings[0], result.stderr


@pytest.mark.parametrize("options, warning", [
    (["--sampler", "ddpm", "--steps", "5"], "--steps has no effect with --sampler ddpm"),
    (["--guidance-scale", "10"], "--guidance-scale has no effect without --guidance"),
    (["--guidance-scale", "10", "--guidance-min-alpha-cumprod", "0.5"],
     "--guidance-scale, --guidance-min-alpha-cumprod have no effect without --guidance"),
])
def test_sampler_options_left_without_effect_are_named(tmp_path, options, warning):
    result = run_cli("sample", "--object", str(tmp_path / "nope.urdf"), *options)
    assert warning in result.stderr and "no such file" in result.stderr.splitlines()[-1]
    # where they do act: DDIM's steps, guidance's options with --guidance
    acting = ["--steps", "5"] if "--steps" in options else ["--guidance", *options]
    quiet = run_cli("sample", "--object", str(tmp_path / "nope.urdf"), *acting)
    assert "no effect" not in quiet.stderr and "no such file" in quiet.stderr


def test_a_bare_object_id_is_found_in_the_one_dataset_holding_it(tmp_path):
    from chairs_gen.cli import _dataset_object
    from chairs_gen.errors import ChairsGenError

    for name in ("chairs-like", "couch-like"):
        (tmp_path / name / "objects").mkdir(parents=True)
        (tmp_path / name / "manifest.json").write_text("{}")
    (tmp_path / "chairs-like" / "objects" / "armchair_0_031").mkdir()
    (tmp_path / "loose" / "objects" / "armchair_0_031").mkdir(parents=True)  # no manifest: not a dataset
    assert _dataset_object("armchair_0_031", tmp_path) == str(tmp_path / "chairs-like" / "objects" / "armchair_0_031")
    assert _dataset_object("sofa_0_014", tmp_path) is None
    (tmp_path / "couch-like" / "objects" / "armchair_0_031").mkdir()
    with pytest.raises(ChairsGenError, match="several prepared datasets; give one of .*chairs-like:armchair_0_031"):
        _dataset_object("armchair_0_031", tmp_path)
