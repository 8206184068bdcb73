"""Denoisers: predict the noise in body tokens given the object, its articulation and an interaction.

Both networks follow the eps_model contract of `diffusion.py`:

    eps = network(x_t (B, T, D), t (B,) long, condition: Condition, drop_condition=False)

`x_t` are `BodyTokenizer` tokens (per-joint layout: T = 24 tokens of D = 10, 54 with hands; flat
layout: T = 1 token of the whole vector). The output is zero at padded entries (`valid` False), and
padded entries of the input are ignored, so the noise there never matters.

- `PoseDenoiser` (the default): a DiT-style transformer over the per-joint tokens. Each token type
  (rotation, translation, shape) has its own input and output Linear; learned token-position
  embeddings; the timestep enters every block through adaptive layer norm (shift, scale, gate;
  zero-initialised, so every block starts as the identity); each block has self-attention among the
  body tokens, cross-attention to the condition tokens, and an MLP.
- `SceneDiffuserDenoiser` (the baseline): SceneDiffuser's pose-generation network (its
  `models/model/unet.py` `UNetModel` with `utils.py`'s ResBlock and SpatialTransformer, config
  `configs/model/unet.yaml`) over the flat layout: blocks of a timestep ResBlock then a transformer
  with self-attention and cross-attention to the scene tokens.

Condition tokens (`ConditionEncoder`, shared by both) are one set that cross-attention reads:
    [null tokens (K)] [object tokens (M) + centre encoding] [articulation tokens (J)] [interaction (1)]
An articulation token is an embedding of the joint's value plus one of its type; padded joints
(`joint_mask` False) are masked out of the attention. Classifier-free guidance: where
`drop_condition` is True the object and articulation tokens are masked out (and zeroed, so nothing
of them can leak) and the K learned null tokens are attended instead; the interaction label becomes
the reserved index 0 ("none"). Where it is False the null tokens are masked. `interaction_drop`
replaces only the label by "none", so a user can leave the interaction open.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from einops import rearrange
from torch import Tensor, nn

from chairs_gen.body.params import NUM_BETAS
from chairs_gen.body.skeleton import NUM_BODY_JOINTS
from chairs_gen.body.tokens import ROTATION, SHAPE, TRANSLATION, BodyTokenizer
from chairs_gen.errors import ChairsGenError
from chairs_gen.objects.articulated import JOINT_TYPE_CODES

__all__ = [
    "NO_INTERACTION", "Condition", "ConditionEncoder", "timestep_embedding",
    "DenoiserConfig", "EncodedCondition", "PoseDenoiser",
    "SceneDiffuserConfig", "SceneDiffuserDenoiser",
]

NO_INTERACTION = 0  # the reserved interaction index: unlabeled / none / left open

# The tokenizer's default layout (per joint, no hands): 22 rotations in 6D, a translation, a shape.
_PER_JOINT_TYPES = (ROTATION,) * (1 + NUM_BODY_JOINTS) + (TRANSLATION, SHAPE)
_PER_JOINT_WIDTHS = (6,) * (1 + NUM_BODY_JOINTS) + (3, NUM_BETAS)
_FLAT_WIDTH = 6 * (1 + NUM_BODY_JOINTS) + 3 + NUM_BETAS


# --------------------------------------------------------------------------------------------------
# The condition


@dataclass(init=False, repr=False, eq=False)
class Condition(Mapping):
    """What a denoiser is conditioned on; every tensor has the batch as dim 0.

    object_tokens    (B, M, C) float   object encoder tokens (PointNet++: 64 x 256)
    joint_values     (B, J) float      articulation state, padded to J (`prepared.MAX_JOINTS`)
    joint_mask       (B, J) bool       which joints exist
    joint_types      (B, J) long       `JOINT_TYPE_CODES` (fixed 0, revolute 1, continuous 2, prismatic 3)
    interaction      (B,) long         interaction label / pose program; 0 = unlabeled / none
    object_centres   (B, M, 3) float   the tokens' centres (canonical frame); needed by networks
                                       built with `use_object_centres`, ignored otherwise
    interaction_drop (B,) bool         where True the label is replaced by 0 ("none"); optional

    It is a `Mapping` of its fields that are set, and `Condition(mapping)` rebuilds one: that is
    what `diffusion.ClassifierFreeGuidance` needs to double a condition along the batch for its
    one-call mode (it rebuilds mappings as `type(condition)({name: torch.cat([v, v]) ...})`; any
    other object makes it fall back to two calls). `Condition(**fields)` is the usual spelling.
    """

    object_tokens: Tensor
    joint_values: Tensor
    joint_mask: Tensor
    joint_types: Tensor
    interaction: Tensor
    object_centres: Tensor | None = None
    interaction_drop: Tensor | None = None

    def __init__(self, tensors: Mapping[str, Tensor | None] | None = None, /, **fields: Tensor | None):
        values = {**(tensors or {}), **fields}
        names = self._field_names()
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ChairsGenError(f"Condition: unknown field(s) {', '.join(unknown)}; the fields are {', '.join(names)}")
        missing = [f.name for f in dataclasses.fields(Condition)
                   if f.default is dataclasses.MISSING and values.get(f.name) is None]
        if missing:
            raise ChairsGenError(f"Condition: missing {', '.join(missing)}")
        for name in names:
            setattr(self, name, values.get(name))
        self._check()

    def _check(self) -> None:
        def fail(message: str):
            raise ChairsGenError(f"Condition: {message}")

        tokens = self.object_tokens
        if tokens.ndim != 3 or tokens.shape[1] == 0:
            fail(f"object_tokens must be (B, M, C) with M >= 1, got {tuple(tokens.shape)}")
        batch, n_tokens = tokens.shape[:2]
        if self.object_centres is not None and tuple(self.object_centres.shape) != (batch, n_tokens, 3):
            fail(f"object_centres must be ({batch}, {n_tokens}, 3) to match object_tokens, "
                 f"got {tuple(self.object_centres.shape)}")
        joints = self.joint_values.shape
        if len(joints) != 2 or joints[0] != batch:
            fail(f"joint_values must be ({batch}, J), got {tuple(joints)}")
        for name in ("joint_mask", "joint_types"):
            if getattr(self, name).shape != joints:
                fail(f"{name} must have joint_values' shape {tuple(joints)}, got {tuple(getattr(self, name).shape)}")
        if self.joint_mask.dtype != torch.bool:
            fail(f"joint_mask must be bool, got {self.joint_mask.dtype}")
        if self.joint_types.is_floating_point() or self.interaction.is_floating_point():
            fail("joint_types and interaction must be integer tensors (indices)")
        if tuple(self.interaction.shape) != (batch,):
            fail(f"interaction must be ({batch},), got {tuple(self.interaction.shape)}")
        drop = self.interaction_drop
        if drop is not None and (tuple(drop.shape) != (batch,) or drop.dtype != torch.bool):
            fail(f"interaction_drop must be a ({batch},) bool tensor, got {tuple(drop.shape)} {drop.dtype}")

    @property
    def batch_size(self) -> int:
        return self.object_tokens.shape[0]

    def to(self, device: torch.device | str) -> Condition:
        return Condition({name: value.to(device) for name, value in self.items()})

    # Mapping over the fields that are set (None fields are left out, and default back to None).
    def __getitem__(self, name: str) -> Tensor:
        value = getattr(self, name, None) if name in self._field_names() else None
        if value is None:
            raise KeyError(name)
        return value

    def __iter__(self) -> Iterator[str]:
        return (name for name in self._field_names() if getattr(self, name) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    @staticmethod
    def _field_names() -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(Condition))

    def __repr__(self) -> str:
        shapes = ", ".join(f"{name}={tuple(value.shape)} {str(value.dtype).removeprefix('torch.')}"
                           for name, value in self.items())
        return f"Condition({shapes})"


def _drop_mask(drop_condition: bool | Tensor, batch: int, device: torch.device) -> Tensor:
    """drop_condition as a (B,) bool tensor."""
    drop = torch.as_tensor(drop_condition, dtype=torch.bool, device=device)
    if drop.ndim == 0:
        return drop.expand(batch)
    if tuple(drop.shape) != (batch,):
        raise ValueError(f"drop_condition must be a bool or a ({batch},) bool tensor, got shape {tuple(drop.shape)}")
    return drop


# --------------------------------------------------------------------------------------------------
# Shared pieces


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal embedding (B, dim) of step indices (B,): [cos(t f_i), sin(t f_i)] with
    frequencies f_i = max_period^(-i / (dim/2)) (the DDPM / SceneDiffuser `timestep_embedding`)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half)
    args = t.float()[:, None] * freqs[None]
    embedding = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    return F.pad(embedding, (0, dim % 2))


class Attention(nn.Module):
    """Multi-head attention of `x` (B, T, width) over `context` (B, L, context_width), itself when
    no context is given. mask (B, L) bool: True where a key may be attended (every row needs one)."""

    def __init__(self, width: int, heads: int, head_dim: int | None = None, context_width: int | None = None,
                 bias: bool = True, dropout: float = 0.0):
        super().__init__()
        head_dim = head_dim or width // heads
        self.heads = heads
        self.query = nn.Linear(width, heads * head_dim, bias=bias)
        self.key_value = nn.Linear(context_width or width, 2 * heads * head_dim, bias=bias)
        self.out = nn.Linear(heads * head_dim, width)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor, context: Tensor | None = None, mask: Tensor | None = None,
                key_value: Tensor | None = None) -> Tensor:
        """`key_value`: `self.key_value(context)` when the caller has it already (then `context`
        is not read)."""
        if key_value is None:
            key_value = self.key_value(x if context is None else context)
        q = rearrange(self.query(x), "b t (h d) -> b h t d", h=self.heads)
        k, v = rearrange(key_value, "b l (two h d) -> two b h l d", two=2, h=self.heads)
        attn_mask = None if mask is None else mask[:, None, None, :]  # broadcast over heads and queries
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask)
        return self.dropout(self.out(rearrange(y, "b h t d -> b t (h d)")))


class PerTypeLinear(nn.Module):
    """One Linear per token type (rotation, translation, shape), each applied to its own tokens.

    Only the types present get a Linear (the flat layout has rotation only), so none is dead. Every
    Linear runs on all T tokens and each token keeps its own type's result: T is small (24 or 54),
    and this keeps one dtype under autocast, which scattering into a buffer would not."""

    def __init__(self, token_types: tuple[int, ...], in_features: int, out_features: int):
        super().__init__()
        kinds = sorted(set(token_types))
        self.linears = nn.ModuleList(nn.Linear(in_features, out_features) for _ in kinds)
        self.register_buffer("slot", torch.tensor([kinds.index(k) for k in token_types]), persistent=False)
        self.register_buffer("position", torch.arange(len(token_types)), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        every_type = torch.stack([linear(x) for linear in self.linears], dim=2)  # (B, T, kinds, out)
        return every_type[:, self.position, self.slot]


class ConditionEncoder(nn.Module):
    """A `Condition` -> context tokens (B, K + M [+ J] [+ 1], width) and their attention mask.

    Object tokens are projected to `width` (or used as they are: `project_objects=False`, then
    width must equal object_dim), plus an MLP encoding of their centres. Articulation tokens: an
    MLP of the joint value plus a joint-type embedding. One interaction-label token. K learned null
    tokens stand in for the object and articulation where the condition is dropped (see the
    module docstring). Nothing depends on the order of the object or articulation tokens.
    """

    def __init__(self, width: int, object_dim: int, *, project_objects: bool = True,
                 use_object_centres: bool = True, use_articulation: bool = True,
                 num_joint_types: int = len(JOINT_TYPE_CODES), use_interaction: bool = True,
                 num_interactions: int = 32, null_tokens: int = 4):
        super().__init__()
        if not project_objects and width != object_dim:
            raise ChairsGenError(f"unprojected object tokens need width == object_dim, got {width} and {object_dim}")
        if null_tokens < 1:
            raise ChairsGenError(f"a condition encoder needs at least one null token, got {null_tokens}")
        self.object_dim, self.num_joint_types, self.num_interactions = object_dim, num_joint_types, num_interactions
        self.object_proj = nn.Linear(object_dim, width) if project_objects else nn.Identity()
        self.centre_mlp = (nn.Sequential(nn.Linear(3, width), nn.SiLU(), nn.Linear(width, width))
                           if use_object_centres else None)
        self.joint_value_mlp = (nn.Sequential(nn.Linear(1, width), nn.SiLU(), nn.Linear(width, width))
                                if use_articulation else None)
        self.joint_type_embedding = nn.Embedding(num_joint_types, width) if use_articulation else None
        self.interaction_embedding = nn.Embedding(num_interactions, width) if use_interaction else None
        self.null_tokens = nn.Parameter(torch.randn(null_tokens, width) * 0.02)

    def forward(self, condition: Condition, drop: Tensor) -> tuple[Tensor, Tensor]:
        """drop: (B,) bool. Returns tokens (B, L, width) and mask (B, L) bool (True = attend)."""
        tokens = condition.object_tokens
        batch, n_objects, object_dim = tokens.shape
        if object_dim != self.object_dim:
            raise ChairsGenError(f"object tokens have width {object_dim}, the network expects {self.object_dim}")
        keep = ~drop
        # Dropped samples get zeros in place of their condition (and masks that hide it), so
        # their context is the same whatever the condition held.
        objects = self.object_proj(torch.where(keep[:, None, None], tokens, 0))
        if self.centre_mlp is not None:
            if condition.object_centres is None:
                raise ChairsGenError("this network encodes the object tokens' centres: give Condition.object_centres")
            objects = objects + self.centre_mlp(torch.where(keep[:, None, None], condition.object_centres, 0))
        parts = [self.null_tokens.to(objects.dtype).expand(batch, -1, -1), objects]
        masks = [drop[:, None].expand(-1, self.null_tokens.shape[0]), keep[:, None].expand(-1, n_objects)]

        if self.joint_value_mlp is not None:
            present = condition.joint_mask & keep[:, None]
            types = torch.where(present, condition.joint_types, 0)
            if types.numel() and not bool(((types >= 0) & (types < self.num_joint_types)).all()):
                raise ChairsGenError(f"joint_types must lie in [0, {self.num_joint_types}), got {condition.joint_types.tolist()}")
            values = torch.where(present, condition.joint_values, 0)[..., None]
            joints = self.joint_value_mlp(values) + self.joint_type_embedding(types)
            parts.append(joints.to(objects.dtype))
            masks.append(present)

        if self.interaction_embedding is not None:
            open_label = drop if condition.interaction_drop is None else drop | condition.interaction_drop
            label = torch.where(open_label, NO_INTERACTION, condition.interaction)
            if not bool(((label >= 0) & (label < self.num_interactions)).all()):
                raise ChairsGenError(f"interaction indices must lie in [0, {self.num_interactions}), "
                                     f"got {condition.interaction.tolist()}")
            parts.append(self.interaction_embedding(label)[:, None].to(objects.dtype))
            masks.append(torch.ones(batch, 1, dtype=torch.bool, device=label.device))
        return torch.cat(parts, 1), torch.cat(masks, 1)


def _check_inputs(x_t: Tensor, t: Tensor, condition, num_tokens: int, token_dim: int,
                  condition_types: tuple[type, ...] = (Condition,)) -> None:
    if x_t.ndim != 3 or tuple(x_t.shape[1:]) != (num_tokens, token_dim):
        raise ValueError(f"x_t must be (B, {num_tokens}, {token_dim}), got {tuple(x_t.shape)}")
    if tuple(t.shape) != (x_t.shape[0],):
        raise ValueError(f"t must have shape ({x_t.shape[0]},), got {tuple(t.shape)}")
    if not isinstance(condition, condition_types):
        names = " or ".join(kind.__name__ for kind in condition_types)
        raise TypeError(f"condition must be a {names}, got {type(condition).__name__}")
    if condition.batch_size != x_t.shape[0]:
        raise ValueError(f"the condition has batch {condition.batch_size}, x_t has {x_t.shape[0]} "
                         "(expand the condition to one entry per sample)")


def _valid_mask(token_widths: tuple[int, ...]) -> Tensor:
    """(T, D) bool: entry d of token i counts where d < token_widths[i] (as `BodyTokenizer.valid`)."""
    return torch.arange(max(token_widths))[None, :] < torch.tensor(token_widths)[:, None]


def object_extent(condition: Condition) -> Tensor:
    """(B, 6): the min and max per axis of the object tokens' centres (the object's bounding box
    as its encoder sees it)."""
    centres = condition.object_centres
    if centres is None:
        raise ChairsGenError("this network reads the object's extent: give Condition.object_centres")
    return torch.cat([centres.amin(1), centres.amax(1)], -1)


# --------------------------------------------------------------------------------------------------
# PoseDenoiser (default)


class TokenLayout:
    """What a denoiser config knows of the tokenizer's layout: one type and one valid width per
    token (`token_types`, `token_widths` fields of the config dataclass)."""

    token_types: tuple[int, ...]
    token_widths: tuple[int, ...]

    @property
    def num_tokens(self) -> int:
        return len(self.token_types)

    @property
    def token_dim(self) -> int:
        return max(self.token_widths)

    @staticmethod
    def layout_of(tokenizer: BodyTokenizer) -> dict:
        """The layout fields for `tokenizer`."""
        return {"token_types": tuple(tokenizer.token_types.tolist()),
                "token_widths": tuple(int(w) for w in tokenizer.valid.sum(1))}

    @classmethod
    def for_tokenizer(cls, tokenizer: BodyTokenizer, **sizes):
        return cls(**cls.layout_of(tokenizer), **sizes)

    def _check_layout(self) -> None:
        """For the configs' `__post_init__`: tuples (JSON gives lists back; tuples compare and
        hash) and one width per token."""
        object.__setattr__(self, "token_types", tuple(int(k) for k in self.token_types))
        object.__setattr__(self, "token_widths", tuple(int(w) for w in self.token_widths))
        if len(self.token_types) != len(self.token_widths) or not self.token_types:
            raise ChairsGenError(f"{type(self).__name__}: token_types and token_widths need one entry per token")


@dataclass(frozen=True)
class DenoiserConfig(TokenLayout):
    """PoseDenoiser sizes. The defaults (width 128, 4 blocks, 4 heads; 1.8 M parameters) train in
    minutes on two CPU cores. A GPU config: `DenoiserConfig(width=512, depth=8, heads=8)`
    (54 M parameters; add `dropout=0.1` for large data). Token layout fields come from the
    tokenizer: use `DenoiserConfig.for_tokenizer(tokenizer, **sizes)`."""

    token_types: tuple[int, ...] = _PER_JOINT_TYPES  # ROTATION / TRANSLATION / SHAPE per token
    token_widths: tuple[int, ...] = _PER_JOINT_WIDTHS  # valid entries per token (D = the largest)
    width: int = 128
    depth: int = 4
    heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.0
    object_dim: int = 256  # the object encoder's token width
    use_object_centres: bool = True
    # the bounding box of the object tokens' centres joins the timestep in every block's adaLN
    # (PoseDenoiser's docstring); off in the shipped model
    use_object_extent: bool = False
    use_articulation: bool = True
    num_joint_types: int = len(JOINT_TYPE_CODES)
    use_interaction: bool = True
    num_interactions: int = 32  # vocabulary size including index 0 = none; the trainer sets it
    null_tokens: int = 4

    def __post_init__(self):
        self._check_layout()
        if self.width % self.heads:
            raise ChairsGenError(f"DenoiserConfig: width {self.width} must divide by heads {self.heads}")


def _modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    return x * (1 + scale) + shift


class DenoiserBlock(nn.Module):
    """Self-attention, cross-attention to the condition tokens, MLP; each pre-normed by a layer
    norm whose shift and scale come from the timestep, and gated by it (adaLN-Zero, as DiT)."""

    def __init__(self, config: DenoiserConfig):
        super().__init__()
        width = config.width
        self.norm_self = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.self_attention = Attention(width, config.heads, dropout=config.dropout)
        self.norm_cross = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.cross_attention = Attention(width, config.heads, dropout=config.dropout)
        self.norm_mlp = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        hidden = int(config.mlp_ratio * width)
        # exact (erf) GELU: on this CPU it runs 3x faster than the tanh approximation
        self.mlp = nn.Sequential(nn.Linear(width, hidden), nn.GELU(), nn.Linear(hidden, width),
                                 nn.Dropout(config.dropout))
        # shift, scale, gate for each of the three sublayers
        self.modulation = nn.Sequential(nn.SiLU(), nn.Linear(width, 9 * width))

    def forward(self, h: Tensor, time: Tensor, context_key_value: Tensor, context_mask: Tensor) -> Tensor:
        """`context_key_value`: `self.cross_attention.key_value` of the context tokens
        (`PoseDenoiser.encode`)."""
        (shift_s, scale_s, gate_s, shift_c, scale_c, gate_c,
         shift_m, scale_m, gate_m) = self.modulation(time)[:, None].chunk(9, dim=-1)
        h = h + gate_s * self.self_attention(_modulate(self.norm_self(h), shift_s, scale_s))
        h = h + gate_c * self.cross_attention(_modulate(self.norm_cross(h), shift_c, scale_c), mask=context_mask,
                                              key_value=context_key_value)
        h = h + gate_m * self.mlp(_modulate(self.norm_mlp(h), shift_m, scale_m))
        return h


@dataclass
class EncodedCondition:
    """A condition as `PoseDenoiser.encode` leaves it: what the network reads of it at every step,
    none of which depends on x_t or t. A sampler's run encodes its condition once and passes this
    in its place (`PoseDiffusion.sample`): the context tokens' keys and values are about a third of
    the network's work at each step, since there are three times as many context tokens as body
    tokens."""

    key_values: list[Tensor]  # per block: (B, L, 2 * width), its cross-attention's keys and values
    mask: Tensor  # (B, L) bool: True where a context token may be attended
    extent: Tensor | None  # (B, width): the object-extent embedding, None without `use_object_extent`

    @property
    def batch_size(self) -> int:
        return self.mask.shape[0]


class PoseDenoiser(nn.Module):
    """The default denoiser: a transformer over per-joint body tokens (see the module docstring).

    forward(x_t (B, T, D), t (B,) long, condition, drop_condition=False) -> eps (B, T, D).

    Initialisation: weights N(0, 0.02) as nanoGPT, biases 0, and the adaLN modulations (shift,
    scale, gate of every block and the final layer) zero, so the network starts as input
    projection -> output projection and every block's parameters get gradients once the gates
    have moved from zero (after the first optimiser step). With the flat layout (T = 1) the
    self-attention's query and key weights get no gradient (softmax over one key is 1).

    `use_object_extent`: an MLP of the object's extent (the min and max per axis of the object
    tokens' centres, metres) is added to the timestep embedding that drives every adaLN, as DiT adds
    its class embedding. Cross-attention reads the object tokens one by one, and an extent is an
    extreme over all of them; a standing body's spot beside the object depends on where the object
    ends. Its last Linear starts at zero, so a network built with it computes what one without it
    computes until it trains: weights trained without it load into it (`--init`) and start equal.
    Where the condition is dropped the extent is zeroed, as the object tokens are.
    """

    def __init__(self, config: DenoiserConfig = DenoiserConfig()):
        super().__init__()
        self.config = config
        width = config.width
        self.register_buffer("valid", _valid_mask(config.token_widths), persistent=False)
        self.input_proj = PerTypeLinear(config.token_types, config.token_dim, width)
        self.token_embedding = nn.Parameter(torch.zeros(config.num_tokens, width))
        self.time_mlp = nn.Sequential(nn.Linear(width, width), nn.SiLU(), nn.Linear(width, width))
        self.extent_mlp = (nn.Sequential(nn.Linear(6, width), nn.SiLU(), nn.Linear(width, width))
                           if config.use_object_extent else None)
        self.condition_encoder = ConditionEncoder(
            width, config.object_dim, use_object_centres=config.use_object_centres,
            use_articulation=config.use_articulation, num_joint_types=config.num_joint_types,
            use_interaction=config.use_interaction, num_interactions=config.num_interactions,
            null_tokens=config.null_tokens)
        # The condition tokens come from different sources at different scales: one norm for all.
        self.context_norm = nn.LayerNorm(width)
        self.blocks = nn.ModuleList(DenoiserBlock(config) for _ in range(config.depth))
        self.final_norm = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.final_modulation = nn.Sequential(nn.SiLU(), nn.Linear(width, 2 * width))
        self.output_proj = PerTypeLinear(config.token_types, width, config.token_dim)

        self.apply(self._init_weights)
        nn.init.normal_(self.token_embedding, std=0.02)
        for modulation in [block.modulation for block in self.blocks] + [self.final_modulation]:
            nn.init.zeros_(modulation[-1].weight)
            nn.init.zeros_(modulation[-1].bias)
        if self.extent_mlp is not None:
            nn.init.zeros_(self.extent_mlp[-1].weight)
            nn.init.zeros_(self.extent_mlp[-1].bias)

    @staticmethod
    def _init_weights(module: nn.Module) -> None:
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, std=0.02)
            if module.bias is not None:
                nn.init.zeros_(module.bias)
        elif isinstance(module, nn.Embedding):
            nn.init.normal_(module.weight, std=0.02)

    def encode(self, condition: Condition, drop_condition: bool | Tensor = False) -> EncodedCondition:
        """What every step reads of `condition` (with `drop_condition` applied), computed once."""
        drop = _drop_mask(drop_condition, condition.batch_size, condition.object_tokens.device)
        context, mask = self.condition_encoder(condition, drop)
        context = self.context_norm(context)
        extent = (None if self.extent_mlp is None
                  else self.extent_mlp(torch.where(drop[:, None], 0, object_extent(condition))))
        return EncodedCondition([block.cross_attention.key_value(context) for block in self.blocks], mask, extent)

    def forward(self, x_t: Tensor, t: Tensor, condition: Condition | EncodedCondition,
                drop_condition: bool | Tensor = False) -> Tensor:
        """`condition`: a `Condition`, or `encode`'s result for it (whose drop is already applied,
        so `drop_condition` must then be left False)."""
        config = self.config
        _check_inputs(x_t, t, condition, config.num_tokens, config.token_dim, (Condition, EncodedCondition))
        if isinstance(condition, EncodedCondition):
            if drop_condition is not False:
                raise ValueError("an EncodedCondition has its drop applied already: encode it with drop_condition")
            encoded = condition
        else:
            encoded = self.encode(condition, drop_condition)
        x = torch.where(self.valid, x_t, 0)  # padded entries hold only noise
        h = self.input_proj(x) + self.token_embedding
        time = self.time_mlp(timestep_embedding(t, config.width))
        if encoded.extent is not None:
            time = time + encoded.extent
        for block, key_value in zip(self.blocks, encoded.key_values):
            h = block(h, time, key_value, encoded.mask)
        shift, scale = self.final_modulation(time)[:, None].chunk(2, dim=-1)
        eps = self.output_proj(_modulate(self.final_norm(h), shift, scale))
        return torch.where(self.valid, eps, 0)


# --------------------------------------------------------------------------------------------------
# SceneDiffuser's network (baseline)


@dataclass(frozen=True)
class SceneDiffuserConfig(TokenLayout):
    """SceneDiffuser's UNetModel settings (`configs/model/unet.yaml`): d_model 512, time_embed_mult
    2, 4 blocks, 8 heads of 64, transformer depth 1, feed-forward mult 2 (GEGLU), transformer
    dropout 0.1, no resblock dropout, no position embedding (its input is one token; here it is
    switched on by default for the per-joint layout).

    Differences, all switchable: its context is the scene model's tokens as they are
    (context_dim = their width); here `use_object_centres` adds an MLP encoding of the token
    centres to them (our PointNet++ tokens are translation-invariant, without the centres the
    network could not tell where the seat is), and `use_articulation` / `use_interaction` append
    articulation and interaction-label tokens (SceneDiffuser has neither), all of object_dim
    width. Set all three False for SceneDiffuser's network exactly, plus the null tokens that
    classifier-free guidance needs (SceneDiffuser has no guidance of that kind).
    """

    token_types: tuple[int, ...] = (ROTATION,)  # the tokenizer's flat layout by default
    token_widths: tuple[int, ...] = (_FLAT_WIDTH,)
    d_model: int = 512
    time_embed_mult: int = 2
    nblocks: int = 4
    heads: int = 8
    head_dim: int = 64
    transformer_depth: int = 1
    mult_ff: int = 2
    resblock_dropout: float = 0.0
    transformer_dropout: float = 0.1
    # Sinusoidal embedding of the token index, added to the input (SceneDiffuser's option, off in
    # its config, whose input is one token). None: on exactly when there is more than one token.
    use_position_embedding: bool | None = None
    norm_groups: int = 32
    object_dim: int = 256  # = SceneDiffuser's context_dim
    use_object_centres: bool = True
    use_articulation: bool = True
    num_joint_types: int = len(JOINT_TYPE_CODES)
    use_interaction: bool = True
    num_interactions: int = 32
    null_tokens: int = 4

    def __post_init__(self):
        self._check_layout()
        if self.use_position_embedding is None:
            object.__setattr__(self, "use_position_embedding", len(self.token_types) > 1)
        inner = self.heads * self.head_dim
        if self.d_model % self.norm_groups or inner % self.norm_groups:
            raise ChairsGenError(f"SceneDiffuserConfig: d_model {self.d_model} and heads * head_dim {inner} "
                                 f"must divide by norm_groups {self.norm_groups} (GroupNorm)")


class ChannelGroupNorm(nn.GroupNorm):
    """GroupNorm over the channels of (B, L, C) tokens (SceneDiffuser normalises (B, C, L))."""

    def forward(self, x: Tensor) -> Tensor:
        return super().forward(x.transpose(1, 2)).transpose(1, 2)


class ResBlock(nn.Module):
    """SceneDiffuser's ResBlock: GN-SiLU-Linear, + timestep embedding, GN-SiLU-Dropout-Linear,
    residual. (Its 1x1 Conv1d over (B, C, L) is this Linear over (B, L, C).)"""

    def __init__(self, channels: int, emb_channels: int, dropout: float, groups: int):
        super().__init__()
        self.in_layers = nn.Sequential(ChannelGroupNorm(groups, channels), nn.SiLU(), nn.Linear(channels, channels))
        self.emb_layers = nn.Sequential(nn.SiLU(), nn.Linear(emb_channels, channels))
        self.out_layers = nn.Sequential(ChannelGroupNorm(groups, channels), nn.SiLU(), nn.Dropout(dropout),
                                        nn.Linear(channels, channels))

    def forward(self, x: Tensor, emb: Tensor) -> Tensor:
        h = self.in_layers(x) + self.emb_layers(emb)[:, None]
        return x + self.out_layers(h)


class GEGLUFeedForward(nn.Module):
    """SceneDiffuser's gated feed-forward: (x W) * gelu(x V), dropout, Linear back."""

    def __init__(self, dim: int, mult: int, dropout: float):
        super().__init__()
        self.proj = nn.Linear(dim, 2 * mult * dim)
        self.out = nn.Sequential(nn.Dropout(dropout), nn.Linear(mult * dim, dim))

    def forward(self, x: Tensor) -> Tensor:
        x, gate = self.proj(x).chunk(2, dim=-1)
        return self.out(x * F.gelu(gate))


class TransformerBlock(nn.Module):
    """SceneDiffuser's BasicTransformerBlock: pre-norm self-attention, cross-attention to the
    context, feed-forward (attention projections without bias, as its CrossAttention)."""

    def __init__(self, dim: int, heads: int, head_dim: int, context_dim: int, mult_ff: int, dropout: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn1 = Attention(dim, heads, head_dim, bias=False, dropout=dropout)
        self.norm2 = nn.LayerNorm(dim)
        self.attn2 = Attention(dim, heads, head_dim, context_width=context_dim, bias=False, dropout=dropout)
        self.norm3 = nn.LayerNorm(dim)
        self.ff = GEGLUFeedForward(dim, mult_ff, dropout)

    def forward(self, x: Tensor, context: Tensor, context_mask: Tensor) -> Tensor:
        x = x + self.attn1(self.norm1(x))
        x = x + self.attn2(self.norm2(x), context, context_mask)
        return x + self.ff(self.norm3(x))


class SpatialTransformer(nn.Module):
    """SceneDiffuser's SpatialTransformer: GN, project in, transformer blocks, project out, residual."""

    def __init__(self, config: SceneDiffuserConfig):
        super().__init__()
        inner = config.heads * config.head_dim
        self.norm = ChannelGroupNorm(config.norm_groups, config.d_model, eps=1e-6)
        self.proj_in = nn.Linear(config.d_model, inner)
        self.blocks = nn.ModuleList(
            TransformerBlock(inner, config.heads, config.head_dim, config.object_dim, config.mult_ff,
                             config.transformer_dropout)
            for _ in range(config.transformer_depth))
        self.proj_out = nn.Linear(inner, config.d_model)

    def forward(self, x: Tensor, context: Tensor, context_mask: Tensor) -> Tensor:
        h = self.proj_in(self.norm(x))
        for block in self.blocks:
            h = block(h, context, context_mask)
        return x + self.proj_out(h)


class SceneDiffuserDenoiser(nn.Module):
    """SceneDiffuser's pose-generation network over the flat token (see SceneDiffuserConfig).

    forward(x_t (B, T, D), t (B,) long, condition, drop_condition=False) -> eps (B, T, D); T = 1
    in the flat layout it was built for; the per-joint layout works too (with the position
    embedding, on by default there). PyTorch's default initialisation, as SceneDiffuser. With T = 1 the
    self-attention's query and key weights (`attn1.query`, the key half of `attn1.key_value`) get
    no gradient: softmax over a single key is 1, as in SceneDiffuser itself.
    """

    def __init__(self, config: SceneDiffuserConfig = SceneDiffuserConfig()):
        super().__init__()
        self.config = config
        d_model, time_dim = config.d_model, config.d_model * config.time_embed_mult
        self.register_buffer("valid", _valid_mask(config.token_widths), persistent=False)
        self.time_embed = nn.Sequential(nn.Linear(d_model, time_dim), nn.SiLU(), nn.Linear(time_dim, time_dim))
        self.in_layers = nn.Linear(config.token_dim, d_model)
        self.condition_encoder = ConditionEncoder(
            config.object_dim, config.object_dim, project_objects=False,
            use_object_centres=config.use_object_centres, use_articulation=config.use_articulation,
            num_joint_types=config.num_joint_types, use_interaction=config.use_interaction,
            num_interactions=config.num_interactions, null_tokens=config.null_tokens)
        self.layers = nn.ModuleList()
        for _ in range(config.nblocks):
            self.layers.append(ResBlock(d_model, time_dim, config.resblock_dropout, config.norm_groups))
            self.layers.append(SpatialTransformer(config))
        self.out_layers = nn.Sequential(ChannelGroupNorm(config.norm_groups, d_model), nn.SiLU(),
                                        nn.Linear(d_model, config.token_dim))

    def forward(self, x_t: Tensor, t: Tensor, condition: Condition, drop_condition: bool | Tensor = False) -> Tensor:
        config = self.config
        _check_inputs(x_t, t, condition, config.num_tokens, config.token_dim)
        drop = _drop_mask(drop_condition, x_t.shape[0], x_t.device)
        time = self.time_embed(timestep_embedding(t, config.d_model))
        h = self.in_layers(torch.where(self.valid, x_t, 0))
        if config.use_position_embedding:
            positions = torch.arange(config.num_tokens, device=x_t.device)
            h = h + timestep_embedding(positions, config.d_model).to(h.dtype)
        context, context_mask = self.condition_encoder(condition, drop)
        for resblock, transformer in zip(self.layers[0::2], self.layers[1::2]):
            h = resblock(h, time)
            h = transformer(h, context, context_mask)
        return torch.where(self.valid, self.out_layers(h), 0)
