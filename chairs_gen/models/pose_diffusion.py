"""`PoseDiffusion`: the object encoder, a denoiser, the body tokenizer and a noise schedule as one
model, trained by `forward(batch, draws)` and sampled by `sample(...)`.

`network = "pose_denoiser"` is the default per-joint transformer; `"scenediffuser"` is the
SceneDiffuser baseline over the flat token layout. Both read the same PointNet++ object tokens,
the articulation state and the interaction label, so the two are trained and compared by the
same code. The model's JSON description (`describe`) holds everything needed to rebuild it:
config, tokenizer statistics and the interaction vocabulary.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import torch
from torch import Tensor, nn

from chairs_gen.body.params import BodyParams
from chairs_gen.body.tokens import BodyTokenizer, TokenizerConfig
from chairs_gen.configs import config_from_dict
from chairs_gen.data.prepared import MAX_JOINTS
from chairs_gen.errors import ChairsGenError
from chairs_gen.models.denoiser import (NO_INTERACTION, Condition, DenoiserConfig, PoseDenoiser, SceneDiffuserConfig,
                                        SceneDiffuserDenoiser)
from chairs_gen.models.diffusion import (PREDICTIONS, EpsilonFromV, NoiseSchedule, check_temperature, cosine_schedule,
                                       denoising_step, linear_schedule, prediction_loss)
from chairs_gen.models.interaction_head import InteractionHead
from chairs_gen.models.joint_loss import JointPositionLoss
from chairs_gen.models.pointnet2 import PointNet2Config, PointNet2Encoder

NETWORKS = ("pose_denoiser", "scenediffuser")
SCHEDULES = ("linear", "cosine")
NONE_LABEL = "none"  # interaction index 0


@dataclass(frozen=True)
class SamplingDefaults:
    """How the model is sampled unless the user says otherwise: they depend on its schedule and fit.

    SceneDiffuser's schedule keeps alphas_cumprod >= 0.60, so DDIM-20 guided at every step suits
    it; a schedule that reaches noise wants more steps and guidance only on its low-noise ones
    (docs/results.md, 2026-12-17)."""

    steps: int = 20  # DDIM steps
    guidance_min_alpha_cumprod: float = 0.0  # physics guidance only where alphas_cumprod >= this
    # the samplers' noise scale (`diffusion.Sampler`); below 1 the samples keep nearer the data
    temperature: float = 1.0
    # that of the body translation's 3 entries alone; None: `temperature`. The shipped model
    # covers the data best, at the data's diversity, with the rotations and shape cooled and the
    # translation not (docs/results.md, "Session of 2026-12-17/18 (23:33-02:33)")
    translation_temperature: float | None = None


@dataclass
class PoseDiffusionConfig:
    network: str = "pose_denoiser"
    tokenizer: dict = field(default_factory=dict)  # TokenizerConfig fields (layout, hands)
    encoder: dict = field(default_factory=dict)  # PointNet2Config fields
    denoiser: dict = field(default_factory=dict)  # DenoiserConfig / SceneDiffuserConfig size fields
    schedule: str = "linear"  # SceneDiffuser's default: 100 steps, betas 1e-4..1e-2
    steps: int = 100
    beta_start: float = 1e-4
    beta_end: float = 1e-2
    # what the denoiser predicts: "epsilon" (DDPM's, SceneDiffuser's) or "v", which trains the
    # noisy steps where the body is placed (diffusion.py's module docstring)
    prediction: str = "epsilon"
    condition_dropout: float = 0.1  # classifier-free guidance: the object/articulation condition
    interaction_dropout: float = 0.3  # the label alone, so it can be left open at sampling
    # hidden width of p(interaction | object, articulation), from which a label left open at
    # sampling is drawn (`interaction_head.py`); 0: no head, an open label samples the marginal
    interaction_head: int = 0
    # the loss weight of the body translation's 3 entries against each other entry's 1: with 145
    # entries, placement (where the body stands beside a sofa or an armchair) is 2 % of the loss
    translation_weight: float = 1.0
    # the weight of the joint-position loss (`joint_loss.py`: the 22 body joints of the predicted
    # x0 against the data's, weighted by alphas_cumprod) beside the token loss; 0: none. Training
    # with it needs the body model (`attach_joint_loss`); sampling does not
    joint_loss_weight: float = 0.0
    sampling: dict = field(default_factory=dict)  # SamplingDefaults fields

    def __post_init__(self):
        if self.network not in NETWORKS:
            raise ChairsGenError(f"unknown network {self.network!r}; choose one of {', '.join(NETWORKS)}")
        if self.schedule not in SCHEDULES:
            raise ChairsGenError(f"unknown schedule {self.schedule!r}; choose one of {', '.join(SCHEDULES)}")
        if self.prediction not in PREDICTIONS:
            raise ChairsGenError(f"unknown prediction {self.prediction!r}; choose one of {', '.join(PREDICTIONS)}")
        if not self.translation_weight > 0:
            raise ChairsGenError(f"translation_weight must be > 0, got {self.translation_weight}")
        if not self.joint_loss_weight >= 0:
            raise ChairsGenError(f"joint_loss_weight must be >= 0, got {self.joint_loss_weight}")


def make_schedule(config: PoseDiffusionConfig) -> NoiseSchedule:
    if config.schedule == "cosine":
        return cosine_schedule(config.steps)
    return linear_schedule(config.steps, config.beta_start, config.beta_end)


class PoseDiffusion(nn.Module):
    def __init__(self, config: PoseDiffusionConfig, tokenizer: BodyTokenizer, interactions: list[str]):
        super().__init__()
        if not interactions or interactions[0] != NONE_LABEL:
            raise ChairsGenError(f"the interaction vocabulary must start with {NONE_LABEL!r}")
        self.config, self.tokenizer, self.interactions = config, tokenizer, list(interactions)
        self.encoder = PointNet2Encoder(config_from_dict(PointNet2Config, config.encoder, "[model.encoder]"))
        sizes = {"object_dim": self.encoder.config.token_dim, "num_interactions": len(interactions), **config.denoiser}
        network, network_config = ((PoseDenoiser, DenoiserConfig) if config.network == "pose_denoiser"
                                   else (SceneDiffuserDenoiser, SceneDiffuserConfig))
        self.denoiser = network(config_from_dict(network_config, {**sizes, **network_config.layout_of(tokenizer)},
                                                 "[model.denoiser]"))
        self.schedule = make_schedule(config)
        self.sampling = config_from_dict(SamplingDefaults, config.sampling, "[model.sampling]")
        if not 1 <= self.sampling.steps <= config.steps or not 0.0 <= self.sampling.guidance_min_alpha_cumprod <= 1.0:
            raise ChairsGenError(f"[model.sampling]: steps must lie in [1, {config.steps}] and "
                                 f"guidance_min_alpha_cumprod in [0, 1], got {self.sampling}")
        for temperature in (self.sampling.temperature, self.sampling.translation_temperature):
            if temperature is not None:
                check_temperature(temperature)
        # the loss weight of each token entry: 0 for padding, translation_weight for transl, else 1
        loss_weights = tokenizer.valid.float() + (config.translation_weight - 1.0) * tokenizer.translation.float()
        self.register_buffer("loss_weights", loss_weights, persistent=False)
        # with fewer than two labels there is nothing to choose between
        self.interaction_head = (InteractionHead(self.encoder.config.token_dim, MAX_JOINTS, len(interactions),
                                                 config.interaction_head)
                                 if config.interaction_head > 0 and len(interactions) > 2 else None)
        self.joint_loss: JointPositionLoss | None = None  # `attach_joint_loss`, for training

    def attach_joint_loss(self, body) -> None:
        """Pose the predicted bodies with `body`'s skeleton in training (`joint_loss_weight` > 0)."""
        device = self.loss_weights.device
        self.joint_loss = JointPositionLoss(body, self.tokenizer).to(device)

    # ------------------------------------------------------------------ description
    def describe(self) -> dict:
        return {"config": dataclasses.asdict(self.config), "tokenizer": self.tokenizer.state(),
                "interactions": self.interactions}

    @staticmethod
    def from_description(description: dict) -> "PoseDiffusion":
        return PoseDiffusion(PoseDiffusionConfig(**description["config"]),
                             BodyTokenizer.from_state(description["tokenizer"]), description["interactions"])

    def interaction_index(self, name: str | None) -> int:
        if name is None or name == NONE_LABEL:
            return NO_INTERACTION
        if name not in self.interactions:
            raise ChairsGenError(f"unknown interaction {name!r}; this model knows: {', '.join(self.interactions[1:])}")
        return self.interactions.index(name)

    # ------------------------------------------------------------------ conditioning
    def condition(self, batch: dict, interaction_drop: Tensor | None = None) -> Condition:
        encoded = self.encoder(batch["points"], batch["normals"], batch["part_labels"], batch.get("fps_indices"))
        tokens, centres = encoded.tokens, encoded.centres
        n = batch["joint_values"].shape[0]
        if tokens.shape[0] == 1 and n > 1:  # one object surface shared by the batch: encode it once
            tokens, centres = tokens.expand(n, -1, -1), centres.expand(n, -1, -1)
        return Condition(object_tokens=tokens, object_centres=centres,
                         joint_values=batch["joint_values"], joint_mask=batch["joint_mask"],
                         joint_types=batch["joint_types"], interaction=batch["interaction_index"],
                         interaction_drop=interaction_drop)

    def draws(self, batch_size: int, generator: torch.Generator) -> dict[str, Tensor]:
        """The random choices of one training step, for `batch_size` samples."""
        shape = (batch_size, self.tokenizer.num_tokens, self.tokenizer.token_dim)
        return {"t": torch.randint(0, self.schedule.num_steps, (batch_size,), generator=generator),
                "noise": torch.randn(shape, generator=generator),
                "drop": torch.rand(batch_size, generator=generator) < self.config.condition_dropout,
                "interaction_drop": torch.rand(batch_size, generator=generator) < self.config.interaction_dropout}

    def forward(self, batch: dict, draws: dict[str, Tensor]) -> tuple[Tensor, dict]:
        condition = self.condition(batch, draws["interaction_drop"])
        schedule = self.schedule.to(batch["tokens"].device)
        x0 = batch["tokens"]
        step = denoising_step(self.denoiser, schedule, x0, condition, t=draws["t"], noise=draws["noise"],
                              drop=draws["drop"])
        loss = prediction_loss(step, schedule, x0, self.loss_weights.expand_as(x0), self.config.prediction)
        total, metrics = loss, {}
        if self.config.joint_loss_weight > 0:
            if self.joint_loss is None:
                raise ChairsGenError("joint_loss_weight > 0: attach the body model first (`attach_joint_loss`)")
            joint_loss = self.joint_loss(step.predicted_x0(schedule, self.config.prediction), x0,
                                         schedule.alphas_cumprod[step.t])
            total = total + self.config.joint_loss_weight * joint_loss
            metrics["joint_loss"] = joint_loss.detach()
        if self.interaction_head is not None:
            head_loss, head_metrics = self.interaction_head.loss(condition)
            total = total + head_loss
            metrics.update(head_metrics)
        if metrics:
            metrics = {"diffusion_loss": loss.detach(), **metrics}
        return total, metrics

    @torch.no_grad()
    def draw_interactions(self, batch: dict, generator: torch.Generator | None = None) -> Tensor:
        """(B,) interaction indices for a batch whose label is left open: drawn from the head's
        p(interaction | object, articulation), or the "none" index where the model has no head."""
        n = batch["joint_values"].shape[0]
        if self.interaction_head is None:
            return torch.full((n,), NO_INTERACTION, dtype=torch.long)
        return self.interaction_head.draw(self.condition(batch), generator)

    # ------------------------------------------------------------------ sampling
    def eps_model(self):
        """The denoiser as the samplers' eps_model (a v-prediction one through `EpsilonFromV`)."""
        return self.denoiser if self.config.prediction == "epsilon" else EpsilonFromV(self.denoiser, self.schedule)

    def sampling_temperature(self, temperature: float, translation_temperature: float | None = None) -> float | Tensor:
        """The samplers' `temperature` for these two (as `SampleSettings.for_model` resolves them):
        one number where they agree (or the second is None), else a (T, D) tensor over the token
        entries, `translation_temperature` on the body translation's and `temperature` on every other."""
        # the samplers check the values (`diffusion.check_temperatures`)
        if translation_temperature is None or translation_temperature == temperature:
            return temperature
        return torch.where(self.tokenizer.translation, float(translation_temperature), float(temperature))

    @torch.no_grad()
    def sample(self, batch: dict, sampler, *, cfg_scale: float = 1.0, guidance=None, generator=None,
               record_trajectory: bool = False):
        """Bodies for each sample of `batch` (object points, articulation, interaction index):
        returns (BodyParams, SampleResult)."""
        from chairs_gen.models.diffusion import ClassifierFreeGuidance, PairedClassifierFreeGuidance, paired_condition

        condition = self.condition(batch)
        shape = (condition.batch_size, self.tokenizer.num_tokens, self.tokenizer.token_dim)
        eps_model = self.eps_model()
        if isinstance(self.denoiser, PoseDenoiser):  # encoded once for every step
            if cfg_scale != 1.0:  # both halves of the guidance's doubled batch, the second dropped
                condition = self.denoiser.encode(*paired_condition(condition, condition.batch_size,
                                                                    condition.object_tokens.device))
                eps_model = PairedClassifierFreeGuidance(eps_model, cfg_scale)
            else:
                condition = self.denoiser.encode(condition)
        elif cfg_scale != 1.0:  # the baseline network: the guidance drops the condition at each step
            eps_model = ClassifierFreeGuidance(eps_model, cfg_scale)
        result = sampler.sample(eps_model, shape, condition, generator=generator, guidance=guidance,
                                record_trajectory=record_trajectory)
        return self.decode(result.x0), result

    def decode(self, tokens: Tensor) -> BodyParams:
        return self.tokenizer.decode(tokens.float().cpu())


def build_pose_diffusion(model_table: dict, tokenizer_params: BodyParams, interactions: list[str]) -> PoseDiffusion:
    """A new model from the recipe's [model] table, its tokenizer fitted on the training bodies."""
    config = config_from_dict(PoseDiffusionConfig, model_table, "[model]")
    tokenizer = BodyTokenizer(config_from_dict(TokenizerConfig, config.tokenizer, "[model.tokenizer]")).fit(tokenizer_params)
    return PoseDiffusion(config, tokenizer, [NONE_LABEL] + [i for i in interactions if i != NONE_LABEL])
