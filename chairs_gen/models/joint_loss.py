"""The joint-position loss: the 22 body joints of the denoiser's predicted body against the data's.

Why: the token loss weighs every entry alike, so an error in the pelvis' rotation, which swings
every joint of the body about the hips, costs what the same error in a wrist does, which moves
none of the 22 joints the metrics (coverage, precision, APD) measure. The joints of the x0 that
the network's output stands for, posed by the body's own skeleton, put the weight where the body
moves (MDM's geometric losses, Tevet et al. 2023, on a noise-predicting denoiser).

Each sample's squared joint error is weighted by alphas_cumprod at its step: the predicted x0 is
(x_t - sqrt(1 - abar) eps) / sqrt(abar), so its error is the noise error amplified by
sqrt((1 - abar) / abar), which abar's weight brings back to at most the noise error's (1 - abar)
times; where the input is nearly noise the prediction is a guess and weighs nearly nothing.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from chairs_gen.body.lbs import pose_joints
from chairs_gen.body.skeleton import BODY_JOINTS
from chairs_gen.body.tokens import BodyTokenizer

JOINT_SCALE = 0.1  # m: a 10 cm error at every joint costs 1, as a noise error of one std per entry does


class JointPositionLoss(nn.Module):
    """Differentiable body joints of normalised tokens, and their weighted squared error.

    Built from a body model's skeleton (`BodyModel`: joint_template, joint_shapedirs, parents);
    the buffers are not saved with a checkpoint, which needs no body to be sampled."""

    def __init__(self, body, tokenizer: BodyTokenizer):
        super().__init__()
        self.tokenizer = tokenizer
        self.register_buffer("joint_template", body.joint_template[:BODY_JOINTS].float().clone(), persistent=False)
        self.register_buffer("joint_shapedirs", body.joint_shapedirs[:BODY_JOINTS].float().clone(), persistent=False)
        self.register_buffer("parents", body.parents[:BODY_JOINTS].clone(), persistent=False)

    def joints(self, tokens: Tensor) -> Tensor:
        """(B, 22, 3) joints (m, the tokens' frame) of (B, T, D) normalised tokens."""
        params = self.tokenizer.decode(tokens.float())
        rotations = torch.cat([params.global_orient[:, None], params.body_pose], 1)
        return pose_joints(params.betas, rotations, self.joint_template, self.joint_shapedirs,
                           self.parents) + params.transl[:, None]

    def forward(self, predicted_x0: Tensor, x0: Tensor, alphas_cumprod: Tensor) -> Tensor:
        """The mean over the batch of abar_t x (mean squared joint distance / JOINT_SCALE^2)."""
        with torch.no_grad():
            target = self.joints(x0)
        squared = ((self.joints(predicted_x0) - target) ** 2).sum(-1).mean(-1) / JOINT_SCALE**2
        return (alphas_cumprod.to(squared) * squared).mean()
