"""Shared fixtures and independent geometric measurements for the tests."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """Each test run builds its own caches (SDF grids, the open body), not ~/.cache's. The xdist
    workers of one run share it, so the open body is built once (under a file lock)."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    os.environ["CHAIRS_GEN_CACHE_DIR"] = str(root / "chairs_gen_cache")
    torch.set_num_threads(1)
    yield


def write_urdf(path: Path, body: str, name: str = "test") -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n{textwrap.dedent(body)}\n</robot>\n')
    return path


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run the installed `chairs-gen` entry point in a subprocess (as a user would)."""
    return subprocess.run([sys.executable, "-m", "chairs_gen.cli", *args], capture_output=True, text=True,
                          cwd=cwd, env={**os.environ, "PYTHONWARNINGS": "default"})


# the rerun CLI of the environment the tests run in (activated or not)
RERUN = str(Path(sys.executable).with_name("rerun"))


def rerun_rrd(command: str, path: Path, *options: str) -> subprocess.CompletedProcess:
    """`rerun rrd COMMAND PATH` (verify, print, ...)."""
    return subprocess.run([RERUN, "rrd", command, *options, str(path)], capture_output=True, text=True)


def assert_verified(path: Path) -> None:
    result = rerun_rrd("verify", path)
    assert result.returncode == 0, result.stderr


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll), written out by hand."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_rotation(axis, angle: float) -> np.ndarray:
    """Rodrigues' formula."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def homogeneous(rotation=None, translation=(0, 0, 0)) -> np.ndarray:
    m = np.eye(4)
    if rotation is not None:
        m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def posed_category_meshes(obj, state, category: str) -> list[trimesh.Trimesh]:
    return [m for m in obj.posed_meshes(state) if m.metadata["category"] == category]


def top_height_above_seat(obj, state, category: str) -> float:
    """Highest point of a category's parts minus the seat height, measured on the posed meshes."""
    meshes = posed_category_meshes(obj, state, category)
    return max(m.bounds[1, 2] for m in meshes) - obj.seat_height(state)


def seat_extent(obj, state) -> np.ndarray:
    """(depth along X, width along Y) of the seat parts' bounding box."""
    bounds = trimesh.util.concatenate(posed_category_meshes(obj, state, "chair_seat")).bounds
    return bounds[1, :2] - bounds[0, :2]


FAKE_SMPLX_VERTICES = 10475


def write_fake_smplx(path: Path, seed: int = 0) -> Path:
    """A structurally valid SMPL-X model file: the exact keys and shapes of SMPLX_NEUTRAL.npz,
    random values (a random template, normalised skinning weights, SMPL-X's kinematic tree), plus
    the pickled dictionaries real files carry."""
    from chairs_gen.body.skeleton import SMPLX_PARENTS

    rng = np.random.default_rng(seed)
    v = FAKE_SMPLX_VERTICES
    weights = rng.random((v, 55)) ** 8
    weights /= weights.sum(1, keepdims=True)
    regressor = rng.random((55, v)) ** 20
    regressor /= regressor.sum(1, keepdims=True)
    kintree = np.array([list(SMPLX_PARENTS), list(range(55))], dtype=np.int64)
    kintree[0, 0] = 4294967295  # as the real files store the root's parent (uint32 -1)
    arrays = dict(
        v_template=rng.normal(scale=0.3, size=(v, 3)),
        f=rng.integers(0, v, size=(20908, 3)).astype(np.uint32),
        shapedirs=rng.normal(scale=0.01, size=(v, 3, 400)),
        posedirs=rng.normal(scale=0.01, size=(v, 3, 486)),
        J_regressor=regressor,
        kintree_table=kintree,
        weights=weights,
        hands_componentsl=rng.normal(size=(45, 45)), hands_componentsr=rng.normal(size=(45, 45)),
        hands_meanl=rng.normal(scale=0.1, size=45), hands_meanr=rng.normal(scale=0.1, size=45),
        lmk_faces_idx=rng.integers(0, 20908, 51), lmk_bary_coords=rng.dirichlet([1, 1, 1], 51),
        dynamic_lmk_faces_idx=rng.integers(0, 20908, (79, 17)),
        dynamic_lmk_bary_coords=rng.dirichlet([1, 1, 1], (79, 17)),
        vt=rng.random((11313, 2)), ft=rng.integers(0, 11313, (20908, 3)),
        joint2num=np.array({"pelvis": 0}, dtype=object), part2num=np.array({"body": 0}, dtype=object),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **arrays)
    return path


@pytest.fixture(scope="session")
def open_body():
    """The open body, built once per test run into the run's shared cache (a file lock keeps the
    two xdist workers from building it twice)."""
    from chairs_gen.body.open_body import load_open_body

    return load_open_body()


@pytest.fixture(scope="module")
def ottoman(tmp_path_factory):
    """A plain 45 cm block, shallower than the thighs: only its top is near a seated body."""
    from chairs_gen.objects import load_object

    return load_object(write_urdf(tmp_path_factory.mktemp("ottoman") / "o.urdf",
                                  '<link name="seat"><visual><geometry><box size="0.36 0.5 0.45"/></geometry></visual></link>'))


def sitting_params(model, obj, state=None, sink: float = 0.0, batch: int = 1, forward: float = 0.0):
    """A person sitting upright on `obj`: hips at 90 degrees, knees at 70 (feet forward of the
    chair's legs), arms out to the sides, the gluteus resting on the sitting surface (then lowered
    by `sink` metres), `forward` metres ahead of the seat centre."""
    import math

    from chairs_gen.body.frames import to_canonical
    from chairs_gen.body.params import BodyParams
    from chairs_gen.geometry import axis_angle_to_matrix

    names = model.joint_names
    p = BodyParams.identity(batch)
    for side in ("left", "right"):
        p.body_pose[:, names.index(f"{side}_hip") - 1] = axis_angle_to_matrix(torch.tensor([-math.pi / 2, 0, 0]))
        p.body_pose[:, names.index(f"{side}_knee") - 1] = axis_angle_to_matrix(torch.tensor([1.2, 0, 0]))
    p = to_canonical(p, model.rest_joints(p.betas)[:, 0])
    out = model(p)
    glute = out.vertices[:, model.vertex_groups["gluteus"]]
    height = obj.seat_height(state)
    p.transl[:] += torch.stack([forward - glute[..., 0].mean(1), torch.zeros(batch), height - sink - glute[..., 2].amin(1)], -1)
    return p
