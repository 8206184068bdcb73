"""`BodyParams`: batched SMPL-X parameters as rotation matrices, and their file format.

Rotations are (..., 3, 3) matrices; conversions to axis-angle and 6D go through
`pytorch_kinematics.transforms`. Files are `.npz` with the standard SMPL-X keys (axis-angle):
`transl (B,3)`, `global_orient (B,3)`, `body_pose (B,63)`, `left_hand_pose (B,45)`,
`right_hand_pose (B,45)`, `betas (B,10)`; AMASS-style keys (`trans`, `root_orient`, `pose_body`,
`pose_hand`, or `poses`) are read too. Missing hands mean flat hands.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np
import torch

from chairs_gen.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, nearest_rotation

from chairs_gen.body.skeleton import NUM_BODY_JOINTS, NUM_HAND_JOINTS
from chairs_gen.errors import ChairsGenError
from chairs_gen.files import load_npz, save_npz

NUM_BETAS = 10
NUM_EXPRESSION = 10  # SMPL-X's default expression coefficients, written as zeros
# keys other tools write beside the parameters; read and ignored
IGNORED_KEYS = {"jaw_pose", "leye_pose", "reye_pose", "expression", "gender", "mocap_frame_rate",
                "mocap_framerate", "mocap_time_length", "surface_model_type", "num_betas", "pose_jaw",
                "pose_eye", "dmpls", "markers", "marker_labels"}
PARAM_KEYS = {"transl", "global_orient", "body_pose", "left_hand_pose", "right_hand_pose", "betas"}
AMASS_KEYS = {"trans", "root_orient", "pose_body", "pose_hand", "poses"}


class BodyParamsError(ChairsGenError):
    """Parameters with wrong shapes, non-finite values or unusable files."""


_SHAPES = {
    "transl": (3,),
    "global_orient": (3, 3),
    "body_pose": (NUM_BODY_JOINTS, 3, 3),
    "left_hand_pose": (NUM_HAND_JOINTS, 3, 3),
    "right_hand_pose": (NUM_HAND_JOINTS, 3, 3),
    "betas": (NUM_BETAS,),
}


@dataclass
class BodyParams:
    """SMPL-X parameters for B bodies; the body model's output of them is in the canonical frame."""

    transl: torch.Tensor
    global_orient: torch.Tensor
    body_pose: torch.Tensor
    left_hand_pose: torch.Tensor
    right_hand_pose: torch.Tensor
    betas: torch.Tensor

    def __post_init__(self):
        batch = None
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, torch.Tensor):
                raise BodyParamsError(f"BodyParams.{f.name} must be a tensor, got {type(value).__name__}")
            expected = _SHAPES[f.name]
            if value.ndim != len(expected) + 1 or tuple(value.shape[1:]) != expected:
                raise BodyParamsError(f"BodyParams.{f.name} must have shape (B, {', '.join(map(str, expected))}), "
                                      f"got {tuple(value.shape)}")
            if batch is None:
                batch = value.shape[0]
            elif value.shape[0] != batch:
                raise BodyParamsError(f"BodyParams.{f.name} has batch {value.shape[0]}, the others {batch}")
            if not torch.isfinite(value).all():
                raise BodyParamsError(f"BodyParams.{f.name} has NaN or infinite values")

    # ------------------------------------------------------------------ construction
    @staticmethod
    def identity(batch: int = 1, dtype=torch.float32, device=None) -> "BodyParams":
        """Zero pose, zero shape, at the origin (T-pose in the body model's own frame)."""
        def eye(*lead):
            return torch.eye(3, dtype=dtype, device=device).expand(*lead, 3, 3).clone()
        return BodyParams(
            torch.zeros(batch, 3, dtype=dtype, device=device), eye(batch), eye(batch, NUM_BODY_JOINTS),
            eye(batch, NUM_HAND_JOINTS), eye(batch, NUM_HAND_JOINTS),
            torch.zeros(batch, NUM_BETAS, dtype=dtype, device=device),
        )

    @staticmethod
    def from_axis_angle(transl, global_orient, body_pose, left_hand_pose=None, right_hand_pose=None,
                        betas=None) -> "BodyParams":
        """From axis-angle arrays with the standard SMPL-X shapes (batched)."""
        transl = torch.as_tensor(transl, dtype=torch.float32)
        batch = transl.shape[0]

        def rot(value, joints):
            if value is None:
                return torch.eye(3).expand(batch, joints, 3, 3).clone()
            value = torch.as_tensor(value, dtype=torch.float32).reshape(batch, joints, 3)
            return axis_angle_to_matrix(value)

        betas = torch.zeros(batch, NUM_BETAS) if betas is None else torch.as_tensor(betas, dtype=torch.float32)
        return BodyParams(transl, rot(global_orient, 1)[:, 0], rot(body_pose, NUM_BODY_JOINTS),
                          rot(left_hand_pose, NUM_HAND_JOINTS), rot(right_hand_pose, NUM_HAND_JOINTS), betas)

    # ------------------------------------------------------------------ views
    @property
    def batch_size(self) -> int:
        return self.transl.shape[0]

    @property
    def device(self) -> torch.device:
        return self.transl.device

    def rotations(self, hands: bool = True) -> torch.Tensor:
        """(B, 22 or 52, 3, 3): root, body [, left hand, right hand] rotations."""
        parts = [self.global_orient[:, None], self.body_pose]
        if hands:
            parts += [self.left_hand_pose, self.right_hand_pose]
        return torch.cat(parts, 1)

    def map(self, fn) -> "BodyParams":
        return BodyParams(*(fn(getattr(self, f.name)) for f in fields(self)))

    def to(self, device=None, dtype=None) -> "BodyParams":
        return self.map(lambda t: t.to(device=device, dtype=dtype))

    def detach(self) -> "BodyParams":
        return self.map(lambda t: t.detach())

    def __getitem__(self, index) -> "BodyParams":
        if isinstance(index, int):
            index = slice(index, index + 1)
        return self.map(lambda t: t[index])

    @staticmethod
    def cat(items: list["BodyParams"]) -> "BodyParams":
        return BodyParams(*(torch.cat([getattr(p, f.name) for p in items]) for f in fields(BodyParams)))

    def with_rows(self, mask: torch.Tensor, rows: "BodyParams") -> "BodyParams":
        """These bodies with those where `mask` (B,) is True replaced, in order, by `rows`."""
        def put(mine: torch.Tensor, theirs: torch.Tensor) -> torch.Tensor:
            out = mine.clone()
            out[mask] = theirs
            return out
        return BodyParams(*(put(getattr(self, f.name), getattr(rows, f.name)) for f in fields(self)))

    def weighted_mean(self, weights: torch.Tensor) -> "BodyParams":
        """C bodies, each the mean of these B under one row of `weights` (C, B), rows summing to 1:
        translation and shape averaged, each rotation the chordal mean (`nearest_rotation` of the
        weighted sum of its matrices)."""
        weights = weights.to(self.transl)
        mean = self.map(lambda t: torch.einsum("cb,b...->c...", weights, t))
        return BodyParams(mean.transl, nearest_rotation(mean.global_orient), nearest_rotation(mean.body_pose),
                          nearest_rotation(mean.left_hand_pose), nearest_rotation(mean.right_hand_pose), mean.betas)

    def axis_angle(self) -> dict[str, np.ndarray]:
        """Standard SMPL-X keys, axis-angle, as float32 numpy arrays."""
        def aa(rot):
            return matrix_to_axis_angle(rot.detach().cpu().double()).float().reshape(rot.shape[0], -1).numpy()
        return {
            "transl": self.transl.detach().cpu().float().numpy(),
            "global_orient": aa(self.global_orient[:, None]),
            "body_pose": aa(self.body_pose),
            "left_hand_pose": aa(self.left_hand_pose),
            "right_hand_pose": aa(self.right_hand_pose),
            "betas": self.betas.detach().cpu().float().numpy(),
        }

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike, **extra: np.ndarray) -> None:
        """Write an `.npz` with the standard SMPL-X keys (plus `extra` arrays), atomically. The face's
        keys are written too, neutral (the product carries jaw and eyes as identity, no expression):
        the `smplx` package's model, built for one body, needs them per body to pose a batch."""
        count = self.batch_size
        face = {"jaw_pose": np.zeros((count, 3), np.float32), "leye_pose": np.zeros((count, 3), np.float32),
                "reye_pose": np.zeros((count, 3), np.float32),
                "expression": np.zeros((count, NUM_EXPRESSION), np.float32)}
        save_npz(path, **self.axis_angle(), **face, **extra)

    @staticmethod
    def load(path: str | os.PathLike, extra_keys: set[str] = frozenset()) -> "BodyParams":
        """Read standard SMPL-X or AMASS-style `.npz`; unknown keys are an error (`extra_keys` are
        allowed, e.g. the scores of a samples file)."""
        return BodyParams.from_npz_arrays(load_npz(path, BodyParamsError), path, extra_keys)

    @staticmethod
    def from_npz_arrays(arrays: dict[str, np.ndarray], path: str | os.PathLike,
                        extra_keys: set[str] = frozenset()) -> "BodyParams":
        """`load` of arrays already read from `path` (named in the errors)."""
        arrays = {k: v for k, v in arrays.items() if k not in IGNORED_KEYS and k not in extra_keys}
        unknown = set(arrays) - PARAM_KEYS - AMASS_KEYS
        if unknown:
            raise BodyParamsError(f"{path}: unknown keys {', '.join(sorted(unknown))}; expected SMPL-X keys "
                                  f"{', '.join(sorted(PARAM_KEYS))}")
        try:
            return _params_from_arrays(arrays)
        except BodyParamsError as exc:
            raise BodyParamsError(f"{path}: {exc}") from None


def _params_from_arrays(arrays: dict[str, np.ndarray]) -> BodyParams:
    if "transl" not in arrays and "trans" in arrays:  # AMASS layout
        arrays = dict(arrays)
        arrays["transl"] = arrays.pop("trans")
        if "poses" in arrays:
            poses = np.atleast_2d(arrays.pop("poses"))
            arrays.setdefault("root_orient", poses[:, :3])
            arrays.setdefault("pose_body", poses[:, 3:66])
            if poses.shape[1] >= 156:
                arrays.setdefault("pose_hand", poses[:, -90:])
        arrays["global_orient"] = arrays.pop("root_orient", None)
        arrays["body_pose"] = arrays.pop("pose_body", None)
        hands = arrays.pop("pose_hand", None)
        if hands is not None:
            hands = np.atleast_2d(hands)
            arrays["left_hand_pose"], arrays["right_hand_pose"] = hands[:, :45], hands[:, 45:90]
    missing = [k for k in ("transl", "global_orient", "body_pose") if arrays.get(k) is None]
    if missing:
        raise BodyParamsError(f"missing keys {', '.join(missing)}")
    transl = np.atleast_2d(arrays["transl"]).astype(np.float32).copy()
    batch = transl.shape[0]
    sizes = {"transl": 3, "global_orient": 3, "body_pose": 63, "left_hand_pose": 45, "right_hand_pose": 45}
    values = {}
    for key, size in sizes.items():
        value = arrays.get(key)
        if value is None:
            values[key] = None
            continue
        value = np.asarray(value, dtype=np.float32).reshape(-1, size) if np.asarray(value).size % size == 0 else None
        if value is None or value.shape[0] not in (1, batch):
            raise BodyParamsError(f"{key} must have shape (B, {size}) with B = {batch}, got {np.shape(arrays[key])}")
        if not np.isfinite(value).all():
            raise BodyParamsError(f"{key} has NaN or infinite values")
        values[key] = np.broadcast_to(value, (batch, size)).copy()
    betas = arrays.get("betas")
    betas = np.zeros((1, NUM_BETAS), np.float32) if betas is None else np.atleast_2d(np.asarray(betas, np.float32))
    if betas.shape[0] not in (1, batch):
        raise BodyParamsError(f"betas must have shape (B, n) with B = {batch}, got {betas.shape}")
    if not np.isfinite(betas).all():
        raise BodyParamsError("betas has NaN or infinite values")
    betas = np.pad(betas[:, :NUM_BETAS], ((0, 0), (0, max(0, NUM_BETAS - betas.shape[1]))))
    return BodyParams.from_axis_angle(values["transl"], values["global_orient"], values["body_pose"],
                                      values["left_hand_pose"], values["right_hand_pose"],
                                      np.broadcast_to(betas, (batch, NUM_BETAS)).copy())
