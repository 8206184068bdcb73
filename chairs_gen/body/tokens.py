"""`BodyTokenizer`: BodyParams <-> (B, T, D) model tokens, with per-dimension normalisation.

Two layouts:
- `per_joint` (default): one token per joint rotation (root + 21 body [+ 30 hand]) in the
  continuous 6D representation, then one translation token and one shape token. Tokens are padded
  to a common width D = 10; `token_types` tells each token's kind and `valid` which entries count.
- `flat`: SceneDiffuser's layout, a single token holding the whole flattened vector.
Normalisation statistics are fitted on training data and travel with the tokenizer (`state`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

from chairs_gen.geometry.rotations import matrix_to_rotation_6d, rotation_6d_to_matrix

from chairs_gen.body.params import NUM_BETAS, BodyParams
from chairs_gen.body.skeleton import NUM_BODY_JOINTS, NUM_HAND_JOINTS
from chairs_gen.errors import ChairsGenError

ROTATION, TRANSLATION, SHAPE = 0, 1, 2
LAYOUTS = ("per_joint", "flat")
MIN_STD = 1e-4


@dataclass(frozen=True)
class TokenizerConfig:
    layout: str = "per_joint"
    hands: bool = False

    def __post_init__(self):
        if self.layout not in LAYOUTS:
            raise ChairsGenError(f"unknown token layout {self.layout!r}; choose one of {', '.join(LAYOUTS)}")


class BodyTokenizer:
    def __init__(self, config: TokenizerConfig = TokenizerConfig(), mean: torch.Tensor | None = None,
                 std: torch.Tensor | None = None):
        self.config = config
        self.num_rotations = 1 + NUM_BODY_JOINTS + (2 * NUM_HAND_JOINTS if config.hands else 0)
        if config.layout == "per_joint":
            self.num_tokens, self.token_dim = self.num_rotations + 2, max(6, 3, NUM_BETAS)
            types = [ROTATION] * self.num_rotations + [TRANSLATION, SHAPE]
            widths = [6] * self.num_rotations + [3, NUM_BETAS]
        else:
            self.num_tokens, self.token_dim = 1, 6 * self.num_rotations + 3 + NUM_BETAS
            types, widths = [ROTATION], [self.token_dim]
        self.token_types = torch.tensor(types, dtype=torch.long)
        self.valid = torch.arange(self.token_dim)[None, :] < torch.tensor(widths)[:, None]  # (T, D)
        self.translation = torch.zeros(self.num_tokens, self.token_dim, dtype=torch.bool)  # (T, D): transl's entries
        if config.layout == "per_joint":
            self.translation[self.num_rotations, :3] = True
        else:
            self.translation[0, 6 * self.num_rotations: 6 * self.num_rotations + 3] = True
        self.mean = torch.zeros(self.num_tokens, self.token_dim) if mean is None else mean.float()
        self.std = torch.ones(self.num_tokens, self.token_dim) if std is None else std.float()

    # ------------------------------------------------------------------ raw layout
    def _raw(self, params: BodyParams) -> torch.Tensor:
        rot6d = matrix_to_rotation_6d(params.rotations(self.config.hands))  # (B, R, 6)
        batch = rot6d.shape[0]
        if self.config.layout == "flat":
            return torch.cat([rot6d.reshape(batch, -1), params.transl, params.betas], -1)[:, None]
        tokens = rot6d.new_zeros(batch, self.num_tokens, self.token_dim)
        tokens[:, : self.num_rotations, :6] = rot6d
        tokens[:, self.num_rotations, :3] = params.transl
        tokens[:, self.num_rotations + 1, :NUM_BETAS] = params.betas
        return tokens

    def _params(self, tokens: torch.Tensor) -> BodyParams:
        batch = tokens.shape[0]
        r = self.num_rotations
        if self.config.layout == "flat":
            flat = tokens[:, 0]
            rot6d = flat[:, : 6 * r].reshape(batch, r, 6)
            transl, betas = flat[:, 6 * r: 6 * r + 3], flat[:, 6 * r + 3:]
        else:
            rot6d = tokens[:, :r, :6]
            transl, betas = tokens[:, r, :3], tokens[:, r + 1, :NUM_BETAS]
        rotations = rotation_6d_to_matrix(rot6d)
        eye = torch.eye(3, dtype=tokens.dtype, device=tokens.device).expand(batch, NUM_HAND_JOINTS, 3, 3)
        body_end = 1 + NUM_BODY_JOINTS
        left = rotations[:, body_end: body_end + NUM_HAND_JOINTS] if self.config.hands else eye.clone()
        right = rotations[:, body_end + NUM_HAND_JOINTS:] if self.config.hands else eye.clone()
        return BodyParams(transl, rotations[:, 0], rotations[:, 1:body_end], left, right, betas)

    # ------------------------------------------------------------------ public
    def encode(self, params: BodyParams, normalise: bool = True) -> torch.Tensor:
        """(B, T, D) tokens; padded entries are 0."""
        tokens = self._raw(params)
        if normalise:
            mean, std = self.mean.to(tokens), self.std.to(tokens)
            tokens = torch.where(self.valid.to(tokens.device), (tokens - mean) / std, torch.zeros_like(tokens))
        return tokens

    def decode(self, tokens: torch.Tensor, normalised: bool = True) -> BodyParams:
        """BodyParams from tokens (6D -> rotation by Gram-Schmidt, so any network output decodes)."""
        if tokens.shape[1:] != (self.num_tokens, self.token_dim):
            raise ChairsGenError(f"tokens must have shape (B, {self.num_tokens}, {self.token_dim}), got {tuple(tokens.shape)}")
        if normalised:
            tokens = tokens * self.std.to(tokens) + self.mean.to(tokens)
        return self._params(tokens)

    def fit(self, params: BodyParams) -> "BodyTokenizer":
        """Per-dimension mean and std of the raw tokens of `params` (the training split)."""
        raw = self._raw(params).double()
        valid = self.valid
        self.mean = torch.where(valid, raw.mean(0), torch.zeros(())).float()
        std = raw.std(0) if raw.shape[0] > 1 else torch.ones_like(raw[0])
        self.std = torch.where(valid, std.clamp(min=MIN_STD), torch.ones(())).float()
        return self

    def state(self) -> dict:
        """JSON-ready: config and statistics (saved with every checkpoint)."""
        return {"config": asdict(self.config), "mean": self.mean.tolist(), "std": self.std.tolist()}

    @staticmethod
    def from_state(state: dict) -> "BodyTokenizer":
        return BodyTokenizer(TokenizerConfig(**state["config"]), torch.tensor(state["mean"]), torch.tensor(state["std"]))
