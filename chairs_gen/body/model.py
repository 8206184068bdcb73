"""`BodyModel`: one interface for the SMPL-X model files and the open (anny-derived) body.

`forward(BodyParams) -> BodyOutput(vertices (B, V, 3), joints (B, 55, 3))` in the frame the
parameters are in (the canonical frame, for the product's parameters). Jaw and eyes are identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import torch

from chairs_gen.body.groups import vertex_groups
from chairs_gen.body.lbs import pose_body, rest_joints
from chairs_gen.body.params import NUM_BETAS, BodyParams
from chairs_gen.body.skeleton import JAW, NUM_JOINTS, SMPLX_JOINT_NAMES, SMPLX_PARENTS


@dataclass
class BodyOutput:
    vertices: torch.Tensor
    joints: torch.Tensor


class BodyModel(torch.nn.Module):
    def __init__(self, name: str, v_template, faces, shapedirs, J_regressor, lbs_weights, posedirs=None,
                 metadata: dict | None = None):
        super().__init__()
        self.name = name
        self.metadata = dict(metadata or {})
        as_float = lambda a: torch.as_tensor(np.asarray(a), dtype=torch.float32)
        self.register_buffer("v_template", as_float(v_template))
        self.register_buffer("faces", torch.as_tensor(np.asarray(faces, dtype=np.int64)))
        self.register_buffer("shapedirs", as_float(shapedirs)[:, :, :NUM_BETAS].contiguous())
        self.register_buffer("J_regressor", as_float(J_regressor))
        self.register_buffer("lbs_weights", as_float(lbs_weights))
        self.register_buffer("posedirs", None if posedirs is None else as_float(posedirs))
        self.register_buffer("parents", torch.tensor(SMPLX_PARENTS, dtype=torch.long))
        self.register_buffer("joint_template", self.J_regressor @ self.v_template)
        self.register_buffer("joint_shapedirs", torch.einsum("jv,vck->jck", self.J_regressor, self.shapedirs))
        self.joint_names = SMPLX_JOINT_NAMES

    @property
    def num_vertices(self) -> int:
        return self.v_template.shape[0]

    def full_rotations(self, params: BodyParams) -> torch.Tensor:
        """(B, 55, 3, 3): root, body, jaw/eyes (identity), hands."""
        eye = torch.eye(3, dtype=params.body_pose.dtype, device=params.device).expand(params.batch_size, 3, 3, 3)
        return torch.cat([params.global_orient[:, None], params.body_pose, eye, params.left_hand_pose,
                          params.right_hand_pose], 1)

    def forward(self, params: BodyParams, vertex_ids: torch.Tensor | None = None) -> BodyOutput:
        """Posed vertices (all, or `vertex_ids` only: (M,) shared or (B, M) per body) and the 55 joints."""
        vertices, joints = pose_body(params.betas, self.full_rotations(params), self.v_template, self.shapedirs,
                                     self.joint_template, self.joint_shapedirs, self.parents, self.lbs_weights,
                                     self.posedirs, vertex_ids)
        offset = params.transl[:, None]
        return BodyOutput(vertices + offset, joints + offset)

    @cached_property
    def vertex_groups(self) -> dict[str, torch.Tensor]:
        """Named vertex index sets (gluteus, back, thighs, hands, feet...) from the skinning weights."""
        groups = vertex_groups(self.lbs_weights.cpu().numpy(), self.v_template.cpu().numpy(),
                               self.joint_template.cpu().numpy())
        return {k: torch.as_tensor(v, device=self.v_template.device) for k, v in groups.items()}

    def rest_joints(self, betas: torch.Tensor | None = None) -> torch.Tensor:
        betas = torch.zeros(1, NUM_BETAS, device=self.v_template.device) if betas is None else betas
        return rest_joints(betas, self.joint_template, self.joint_shapedirs)

    def stature(self, betas: torch.Tensor | None = None) -> torch.Tensor:
        """Standing height (m) of the rest mesh along SMPL-X's up axis (+Y) for each shape."""
        betas = torch.zeros(1, NUM_BETAS, device=self.v_template.device) if betas is None else betas
        vertices = self.v_template + torch.einsum("vck,bk->bvc", self.shapedirs, betas)
        return vertices[..., 1].amax(-1) - vertices[..., 1].amin(-1)

    def info(self) -> dict:
        return {
            "name": self.name,
            "vertices": self.num_vertices,
            "faces": int(self.faces.shape[0]),
            "joints": list(self.joint_names),
            "num_betas": NUM_BETAS,
            "pose_correctives": self.posedirs is not None,
            "stature_m": round(float(self.stature()[0]), 4),
            "vertex_groups": {k: int(v.numel()) for k, v in self.vertex_groups.items()},
            **{k: v for k, v in self.metadata.items() if isinstance(v, (str, int, float, bool))},
        }


assert NUM_JOINTS == len(SMPLX_JOINT_NAMES) and JAW == SMPLX_JOINT_NAMES.index("jaw")
