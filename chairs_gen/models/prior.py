"""The CHAIRS paper's interaction prior: a conditional VAE over object occupancy given the human.

The encoder sees the object's occupancy at the top resolution and downsamples it with strided 3-D
convolutions; before each of them the human's occupancy at that level's resolution is concatenated
as one more channel (fusion by concatenation), so the human enters at every scale. An MLP turns the
coarsest features into the latent mean and log-variance. The decoder starts from z and a small code
of the coarsest human grid, upsamples with transposed 3-D convolutions back to the top resolution,
again concatenating the human at each level, and predicts object occupancy logits.

The plausibility score of a (human, object) pair is `||mu||`, the norm of the encoder's latent
mean: training pulls real pairs towards the prior's centre (KL) and pushes perturbed objects at
least a margin further out (contrastive hinge), so lower = more plausible.

Grids are (B, 1, R, R, R) float occupancies in the body's pelvis/heading cube
(`chairs_gen.body.voxels`); `human_voxels` is a sequence with one grid per `config.resolutions`.

Changes from the paper's code (jnnan/chairs, `models_cvae.py`), and why:
- GroupNorm instead of BatchNorm: a pair's score must not depend on which other pairs share its
  batch, and must be the same in training and evaluation (BatchNorm's batch statistics differ
  between the real and the perturbed batch, which the contrastive term could exploit).
- The decoder's input is z plus a learned code of the coarsest human grid (the paper's decoder
  gets the human only from the second level on).
- Losses are means, not sums (weights independent of the grid size), the reconstruction is
  class-balanced (occupied and empty voxels weigh half each), and the contrastive term is a hinge
  on the latent-mean norms with a margin, as the paper's text describes.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from chairs_gen.configs import config_from_dict


@dataclass
class PriorConfig:
    """Model size and loss weights.

    The default is sized for CPU training: a 32^3 top grid, 16..128 channels, 1.6 M parameters,
    ~0.35 s per step at batch 16 on one core (a few hundred steps in a few minutes), and 32
    candidates scored in ~30-60 ms. `PriorConfig.paper()` is the paper's 64^3 model with 64..512
    channels (32 M parameters; ~35 s per training step and ~2-4 s per 32 scores on this CPU: a
    GPU model). Note that with "centre inside" occupancy a body fills only a few voxels of an
    8^3 grid and usually none of a 4^3 one, so the coarsest levels carry little of the human.
    """

    resolutions: tuple[int, ...] = (32, 16, 8, 4)  # top first; each half the previous
    channels: tuple[int, ...] = (16, 32, 64, 128)  # encoder outputs, one per resolution
    latent: int = 16  # the paper's training script uses 16
    mlp_width: int = 128  # hidden width of the encoder's mu/log-variance MLP
    human_code: int = 32  # size of the decoder's code of the coarsest human grid
    w_recon: float = 1.0
    w_kl: float = 0.1  # with margin 2: AUROC 0.86, against 0.83 with 0.01 and 1 (1,050 steps, default data)
    w_penetration: float = 10.0  # the term is a mean over all voxels, ~1 % of which are human
    w_contrastive: float = 1.0
    margin: float = 2.0  # in latent units (the KL term keeps real means at about unit scale)
    contrastive: bool = True  # False: the ablation without the contrastive term
    balanced_recon: bool = True  # occupied and empty voxels contribute half each to the BCE
    # training augmentation (`data.voxel_pairs.augment_pairs`): mirrored pairs, fresh negatives
    mirror: bool = True
    fresh_negatives: float = 0.5  # the fraction of negatives displaced anew each step

    def __post_init__(self):
        self.resolutions, self.channels = tuple(self.resolutions), tuple(self.channels)
        if len(self.resolutions) != len(self.channels) or not self.resolutions:
            raise ValueError(f"one channel width per resolution: {self.resolutions} vs {self.channels}")
        for finer, coarser in zip(self.resolutions, self.resolutions[1:]):
            if finer != 2 * coarser:
                raise ValueError(f"each resolution must be half the previous, got {self.resolutions}")
        if self.resolutions[-1] % 2:
            raise ValueError(f"the coarsest resolution is downsampled once more; it must be even, got {self.resolutions}")

    @staticmethod
    def paper() -> "PriorConfig":
        """The paper's size: 64/32/16/8 human grids, encoder channels 64..512, latent 16."""
        return PriorConfig(resolutions=(64, 32, 16, 8), channels=(64, 128, 256, 512), latent=16, mlp_width=256)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @staticmethod
    def from_dict(data: dict) -> "PriorConfig":
        return config_from_dict(PriorConfig, data, "[model] (prior)")


def group_norm(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(math.gcd(8, channels), channels)


class InteractionPrior(nn.Module):
    """cVAE: object occupancy conditioned on multi-resolution human occupancy."""

    def __init__(self, config: PriorConfig):
        super().__init__()
        self.config = config
        res, ch = config.resolutions, config.channels
        self.coarse = res[-1] // 2  # spatial size after the last strided convolution
        # encoder: level i takes (features at res[i]) + (human at res[i]) -> ch[i] at res[i] / 2
        inputs = (1,) + ch[:-1]
        self.encoder_levels = nn.ModuleList(
            nn.Sequential(nn.Conv3d(c_in + 1, c_out, 4, stride=2, padding=1), group_norm(c_out), nn.LeakyReLU(0.2))
            for c_in, c_out in zip(inputs, ch))
        flat = ch[-1] * self.coarse ** 3
        self.to_latent = nn.Sequential(nn.Linear(flat, config.mlp_width), nn.LeakyReLU(0.2),
                                       nn.Linear(config.mlp_width, 2 * config.latent))
        # decoder: z + human code -> ch[-1] at res[-1] / 2; level i upsamples to res[i], then the
        # human at res[i] is concatenated for the next level (or the head at the top)
        self.human_code = nn.Sequential(nn.Linear(res[-1] ** 3, config.human_code), nn.LeakyReLU(0.2))
        self.from_latent = nn.Linear(config.latent + config.human_code, flat)
        head_width = max(ch[0] // 2, 1)
        outputs = (head_width,) + ch[:-1]  # level i outputs the width of encoder level i - 1
        self.decoder_levels = nn.ModuleList()
        for i in range(len(res)):  # index i outputs res[i]; the coarsest level starts from z
            c_in = ch[-1] if i == len(res) - 1 else outputs[i + 1] + 1
            self.decoder_levels.append(nn.Sequential(
                nn.ConvTranspose3d(c_in, outputs[i], 4, stride=2, padding=1), group_norm(outputs[i]), nn.ReLU()))
        # per-voxel MLP (the paper's two 1x1x1 convolutions), applied as Linear layers on a
        # channels-last view: the same maths, ~5x faster than 1x1x1 Conv3d on the CPU
        self.head = nn.Sequential(nn.Linear(head_width + 1, head_width), nn.ReLU(), nn.Linear(head_width, 1))

    def _check(self, object_voxels: torch.Tensor | None, human_voxels: Sequence[torch.Tensor]) -> None:
        res = self.config.resolutions
        if len(human_voxels) != len(res):
            raise ValueError(f"expected {len(res)} human grids (resolutions {res}), got {len(human_voxels)}")
        for r, h in zip(res, human_voxels):
            if tuple(h.shape[1:]) != (1, r, r, r):
                raise ValueError(f"human grid at resolution {r} must be (B, 1, {r}, {r}, {r}), got {tuple(h.shape)}")
        if object_voxels is not None and tuple(object_voxels.shape[1:]) != (1, res[0], res[0], res[0]):
            raise ValueError(f"object grid must be (B, 1, {res[0]}, {res[0]}, {res[0]}), got {tuple(object_voxels.shape)}")

    def encode(self, object_voxels: torch.Tensor, human_voxels: Sequence[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Latent mean and log-variance (B, latent) of the object given the human."""
        self._check(object_voxels, human_voxels)
        x = object_voxels
        for level, human in zip(self.encoder_levels, human_voxels):
            x = level(torch.cat([x, human.to(x.dtype)], 1))
        mu, logvar = self.to_latent(x.flatten(1)).chunk(2, dim=-1)
        return mu, logvar

    def decode(self, z: torch.Tensor, human_voxels: Sequence[torch.Tensor]) -> torch.Tensor:
        """Object occupancy logits (B, 1, R, R, R) at the top resolution."""
        self._check(None, human_voxels)
        code = self.human_code(human_voxels[-1].flatten(1).to(z.dtype))
        x = self.from_latent(torch.cat([z, code], -1))
        x = F.relu(x.view(z.shape[0], self.config.channels[-1], self.coarse, self.coarse, self.coarse))
        for i in reversed(range(len(self.decoder_levels))):
            x = torch.cat([self.decoder_levels[i](x), human_voxels[i].to(x.dtype)], 1)
        return self.head(x.movedim(1, -1)).movedim(-1, 1)

    def forward(self, object_voxels: torch.Tensor, human_voxels: Sequence[torch.Tensor]):
        """(logits, mu, logvar); z is sampled in training and is mu in evaluation."""
        mu, logvar = self.encode(object_voxels, human_voxels)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if self.training else mu
        return self.decode(z, human_voxels), mu, logvar

    @property
    def resolutions(self) -> tuple[int, ...]:
        """The human grids' resolutions, top first; the object grid is at the top one."""
        return self.config.resolutions

    def score(self, object_voxels: torch.Tensor, human_voxels: Sequence[torch.Tensor]) -> torch.Tensor:
        """The paper's plausibility score (B,): ||mu||, lower = more plausible."""
        return self.encode(object_voxels, human_voxels)[0].norm(dim=-1)


class PriorEnsemble(nn.Module):
    """Priors trained alike from different seeds, scoring as one: the mean of their `||mu||`.

    Each member learns its few dozen training objects its own way, so on held-out objects their
    mistakes are partly independent and the mean ranks pairs better than any one member (three
    seeds of `training/prior.toml`: test AUROC 0.903 against 0.890-0.896, docs/results.md). The
    members see the same grids, so they must share their resolutions; widths may differ."""

    def __init__(self, members: Sequence[InteractionPrior]):
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least two members, got {len(members)}")
        resolutions = sorted({member.resolutions for member in members})
        if len(resolutions) > 1:
            raise ValueError(f"the members voxelise at different resolutions: {resolutions}")
        self.members = nn.ModuleList(members)

    @property
    def resolutions(self) -> tuple[int, ...]:
        return self.members[0].resolutions

    def score(self, object_voxels: torch.Tensor, human_voxels: Sequence[torch.Tensor]) -> torch.Tensor:
        """The members' mean score (B,), lower = more plausible."""
        return torch.stack([member.score(object_voxels, human_voxels) for member in self.members]).mean(0)


# ----------------------------------------------------------------------------- losses
def reconstruction_loss(logits: torch.Tensor, target: torch.Tensor, balanced: bool = True) -> torch.Tensor:
    """Binary cross-entropy with logits; balanced: the mean over occupied voxels and the mean over
    empty voxels weigh half each (occupancy is sparse: a few % of the cube)."""
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    if not balanced:
        return bce.mean()
    occupied = target.sum()
    empty = target.numel() - occupied
    return 0.5 * (bce * target).sum() / occupied.clamp(min=1) + 0.5 * (bce * (1 - target)).sum() / empty.clamp(min=1)


def kl_divergence(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, exp(logvar)) || N(0, I)), closed form, summed over the latent, mean over the batch."""
    return (-0.5 * (1 + logvar - mu.square() - logvar.exp()).sum(-1)).mean()


def penetration_loss(object_logits: torch.Tensor, human_top: torch.Tensor) -> torch.Tensor:
    """Mean over voxels of predicted object occupancy x human occupancy (top resolution)."""
    return (torch.sigmoid(object_logits) * human_top).mean()


def contrastive_loss(norm_real: torch.Tensor, norm_perturbed: torch.Tensor, margin: float) -> torch.Tensor:
    """Hinge max(0, ||mu(O,H)|| - ||mu(O',H)|| + margin), mean over the batch."""
    return F.relu(norm_real - norm_perturbed + margin).mean()


def prior_loss(model: InteractionPrior, object_voxels: torch.Tensor, human_voxels: Sequence[torch.Tensor],
               perturbed_object_voxels: torch.Tensor | None, config: PriorConfig) -> tuple[torch.Tensor, dict]:
    """Weighted reconstruction + KL + penetration (+ contrastive) loss and every term as a float."""
    batch = object_voxels.shape[0]
    if config.contrastive and perturbed_object_voxels is None:
        raise ValueError("the contrastive term needs perturbed objects (or config.contrastive = False)")
    if config.contrastive:  # real and perturbed objects through the encoder in one pass
        both = [torch.cat([h, h]) for h in human_voxels]
        mu_all, logvar_all = model.encode(torch.cat([object_voxels, perturbed_object_voxels]), both)
        mu, logvar, mu_perturbed = mu_all[:batch], logvar_all[:batch], mu_all[batch:]
    else:
        mu, logvar = model.encode(object_voxels, human_voxels)
        mu_perturbed = None
    z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar) if model.training else mu
    logits = model.decode(z, human_voxels)
    terms = {
        "recon": reconstruction_loss(logits, object_voxels, config.balanced_recon),
        "kl": kl_divergence(mu, logvar),
        "penetration": penetration_loss(logits, human_voxels[0]),
    }
    norm_real = mu.norm(dim=-1)
    if mu_perturbed is not None:
        norm_perturbed = mu_perturbed.norm(dim=-1)
        terms["contrastive"] = contrastive_loss(norm_real, norm_perturbed, config.margin)
    else:
        terms["contrastive"] = torch.zeros((), device=mu.device)
    loss = (config.w_recon * terms["recon"] + config.w_kl * terms["kl"] + config.w_penetration * terms["penetration"]
            + (config.w_contrastive * terms["contrastive"] if config.contrastive else 0))
    metrics = {name: float(value.detach()) for name, value in terms.items()}
    metrics["loss"] = float(loss.detach())
    metrics["score_real"] = float(norm_real.detach().mean())
    if mu_perturbed is not None:
        metrics["score_perturbed"] = float(norm_perturbed.detach().mean())
    return loss, metrics


# ----------------------------------------------------------------------------- evaluation
def auroc(scores_real, scores_fake) -> float:
    """Area under the ROC curve for telling fake from real pairs by score (higher = fake): the
    Mann-Whitney U statistic, P(fake > real) + 0.5 P(tie), computed exactly from average ranks."""
    real = torch.as_tensor(scores_real, dtype=torch.float64).flatten()
    fake = torch.as_tensor(scores_fake, dtype=torch.float64).flatten()
    if real.numel() == 0 or fake.numel() == 0:
        raise ValueError("auroc needs at least one real and one fake score")
    values = torch.cat([real, fake])
    _, inverse, counts = torch.unique(values, sorted=True, return_inverse=True, return_counts=True)
    end = counts.cumsum(0).to(torch.float64)  # 1-based rank of each tie group's last member
    average_rank = end - (counts - 1) / 2  # ties share the mean of their ranks
    rank_sum_fake = average_rank[inverse[real.numel():]].sum()
    n_fake = fake.numel()
    u_fake = rank_sum_fake - n_fake * (n_fake + 1) / 2
    return float(u_fake / (real.numel() * n_fake))
