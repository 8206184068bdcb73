"""Diffusion: noise schedules, samplers, classifier-free and physics guidance, the training loss.

The pieces are independent of the network, in the manner of `diffusers` schedulers:

- `NoiseSchedule` holds the DDPM quantities of one beta schedule (`linear_schedule` is
  SceneDiffuser's default: 100 steps, betas 1e-4..1e-2; `cosine_schedule` is Nichol & Dhariwal's).
- A denoiser is any callable `eps_model(x_t, t, condition) -> eps` (epsilon prediction), where
  `x_t` is (B, ...) float32, `t` a (B,) long tensor of step indices in [0, steps) and `condition`
  an opaque object handed through unchanged. Networks meant for classifier-free guidance also
  take a keyword `drop_condition` (see `ClassifierFreeGuidance`).
- Samplers (`DDPMSampler`, `DDIMSampler`) share `sample(eps_model, shape, condition, ...)` and
  return a `SampleResult`; both take a `temperature` that scales the noise they draw (`Sampler`).
  `ClassifierFreeGuidance` wraps a network into another eps_model; `PhysicsGuidance` is the
  optional `guidance` hook of `sample`.
- `diffusion_loss` is the MSE used in training, against the noise (epsilon prediction, DDPM's)
  or against v = sqrt(abar_t) eps - sqrt(1 - abar_t) x0 (`prediction="v"`, Salimans & Ho 2022).
  It is `denoising_step` (noise x0, run the network: a `DenoisingStep`, which also gives the x0 the
  output stands for) and `prediction_loss`, so that a model can add terms on the same step.
  A v-network enters the samplers through `EpsilonFromV`, which makes it an eps_model.
  Why v: with eps prediction the loss weighs the implied x0 error by the SNR, so where the
  schedule reaches noise (the default recipe's) the steps that decide the body's placement are
  barely trained, and x0 = (x_t - sqrt(1 - abar) eps) / sqrt(abar) amplifies the network's error
  there by 1 / sqrt(abar) (Lin et al. 2024, "Common diffusion noise schedules and sample steps are
  flawed"). The v loss weighs the x0 error by SNR + 1, at least 1 at every step.

Step indices follow DDPM's code: `t = 0` is the first noising step, `x_t` has been noised `t + 1`
times, and sampling runs `t = steps-1, ..., 0`, ending at the data.

Note on the default linear schedule: with 100 steps and betas up to 1e-2 the signal is not
destroyed, alphas_cumprod[-1] ~= 0.60, so x_T = 0.78 x_0 + 0.63 eps. Sampling starts from
N(0, I) nevertheless (as SceneDiffuser does); the network learns to cope with the mismatch, but
exact reverse-process statements (samples distributed like the data) hold only for schedules that
reach noise, such as `cosine_schedule`.
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import torch
from torch import Tensor

from chairs_gen.errors import ChairsGenError

__all__ = [
    "NoiseSchedule", "linear_schedule", "cosine_schedule",
    "EpsModel", "Guidance", "ClassifierFreeGuidance", "PhysicsGuidance", "LowNoiseGuidance",
    "SampleResult", "Sampler", "DDPMSampler", "DDIMSampler",
    "diffusion_loss", "denoising_step", "prediction_loss", "DenoisingStep",
    "PREDICTIONS", "EpsilonFromV", "DiffusionError", "check_temperature", "check_temperatures",
]

PREDICTIONS = ("epsilon", "v")  # what a network predicts: the noise, or v (see the module docstring)


class DiffusionError(ChairsGenError):
    """A schedule, sampler or guidance setting that cannot be used (step counts, scales, ranges)."""


class EpsModel(Protocol):
    """The denoiser contract: predict the noise in `x_t` at step `t` given `condition`."""

    def __call__(self, x_t: Tensor, t: Tensor, condition: Any) -> Tensor: ...


class Guidance(Protocol):
    """Sampling-time guidance: the (clipped, scaled) gradient of an objective at the step mean.

    The sampler moves the mean by `-variance * guidance(x_mean, t)`; see `PhysicsGuidance`."""

    def __call__(self, x_mean: Tensor, t: Tensor) -> Tensor: ...


def _per_sample(values: Tensor, t: Tensor, like: Tensor) -> Tensor:
    """values[t] shaped (B, 1, ..., 1) so that it broadcasts against `like` (B, ...)."""
    if t.ndim != 1 or t.shape[0] != like.shape[0]:
        raise ValueError(f"t must have shape ({like.shape[0]},) to match x {tuple(like.shape)}, got {tuple(t.shape)}")
    return values[t].reshape(-1, *([1] * (like.ndim - 1))).to(like.dtype)


def _randn(shape: Sequence[int], generator: torch.Generator | None, device: torch.device) -> Tensor:
    # Draw on the generator's own device (a CPU generator cannot fill a CUDA tensor), then move.
    if generator is None:
        return torch.randn(tuple(shape), device=device, dtype=torch.float32)
    return torch.randn(tuple(shape), generator=generator, device=generator.device,
                       dtype=torch.float32).to(device)


def _rand(shape: Sequence[int], generator: torch.Generator | None, device: torch.device) -> Tensor:
    if generator is None:
        return torch.rand(tuple(shape), device=device)
    return torch.rand(tuple(shape), generator=generator, device=generator.device).to(device)


# --------------------------------------------------------------------------------------------------
# Schedules


class NoiseSchedule:
    """The DDPM quantities of a beta schedule, as (steps,) float32 tensors on one device.

    Derived values are computed in float64 and then stored as float32, so long products such as
    `alphas_cumprod` do not accumulate float32 rounding.
    """

    betas: Tensor
    alphas: Tensor
    alphas_cumprod: Tensor
    alphas_cumprod_prev: Tensor  # alphas_cumprod[t-1], with 1 for t = 0
    sqrt_alphas_cumprod: Tensor
    sqrt_one_minus_alphas_cumprod: Tensor
    sqrt_recip_alphas_cumprod: Tensor
    sqrt_recipm1_alphas_cumprod: Tensor
    posterior_variance: Tensor  # beta-tilde; 0 at t = 0
    posterior_log_variance_clipped: Tensor
    posterior_mean_coef1: Tensor  # multiplies x0
    posterior_mean_coef2: Tensor  # multiplies x_t

    _TENSORS = ("betas", "alphas", "alphas_cumprod", "alphas_cumprod_prev", "sqrt_alphas_cumprod",
                "sqrt_one_minus_alphas_cumprod", "sqrt_recip_alphas_cumprod", "sqrt_recipm1_alphas_cumprod",
                "posterior_variance", "posterior_log_variance_clipped", "posterior_mean_coef1",
                "posterior_mean_coef2")

    def __init__(self, betas: Tensor | Sequence[float]):
        betas = torch.as_tensor(betas, dtype=torch.float64).detach()
        if betas.ndim != 1 or betas.numel() < 2:
            raise DiffusionError(f"a noise schedule needs a 1-D tensor of at least 2 betas, got shape {tuple(betas.shape)}")
        if not bool(((betas > 0) & (betas < 1)).all()):
            raise DiffusionError(f"betas must lie in (0, 1), got range [{betas.min().item():g}, {betas.max().item():g}]")
        device = betas.device
        betas = betas.cpu()  # float64 arithmetic on the CPU (some accelerators have no float64)
        alphas = 1.0 - betas
        alphas_cumprod = torch.cumprod(alphas, dim=0)
        alphas_cumprod_prev = torch.cat([torch.ones(1, dtype=torch.float64), alphas_cumprod[:-1]])
        posterior_variance = betas * (1.0 - alphas_cumprod_prev) / (1.0 - alphas_cumprod)
        values = {
            "betas": betas,
            "alphas": alphas,
            "alphas_cumprod": alphas_cumprod,
            "alphas_cumprod_prev": alphas_cumprod_prev,
            "sqrt_alphas_cumprod": alphas_cumprod.sqrt(),
            "sqrt_one_minus_alphas_cumprod": (1.0 - alphas_cumprod).sqrt(),
            "sqrt_recip_alphas_cumprod": alphas_cumprod.rsqrt(),
            "sqrt_recipm1_alphas_cumprod": (1.0 / alphas_cumprod - 1.0).sqrt(),
            "posterior_variance": posterior_variance,
            # beta-tilde is 0 at t = 0; like DDPM, the log uses beta-tilde[1] there instead of -inf
            # (it is never used to add noise: the last step is noiseless).
            "posterior_log_variance_clipped": torch.log(torch.cat([posterior_variance[1:2], posterior_variance[1:]])),
            "posterior_mean_coef1": betas * alphas_cumprod_prev.sqrt() / (1.0 - alphas_cumprod),
            "posterior_mean_coef2": (1.0 - alphas_cumprod_prev) * alphas.sqrt() / (1.0 - alphas_cumprod),
        }
        for name, value in values.items():
            setattr(self, name, value.to(device=device, dtype=torch.float32))

    @property
    def num_steps(self) -> int:
        return self.betas.shape[0]

    @property
    def device(self) -> torch.device:
        return self.betas.device

    def alphas_cumprod_float64(self) -> Tensor:
        """alphas_cumprod recomputed in float64 on the CPU, for what needs more than the stored
        float32: ratios of products near 1 (DDIM's 1 - a / a'), terminal SNRs of 1e-5."""
        return torch.cumprod(1.0 - self.betas.double().cpu(), dim=0)

    @property
    def terminal_snr(self) -> float:
        """abar_T / (1 - abar_T), the signal-to-noise ratio q(x_T | x0) keeps at the last step.

        Samplers start from N(0, I), which is what training showed the network at step T only when
        this is near 0. SceneDiffuser's 100 linear steps to beta 1e-2 keep 1.5 (x_T is 0.78 x0 +
        0.63 noise), so sampling begins far from anything the network was trained on (Lin et al.
        2024, "Common diffusion noise schedules and sample steps are flawed")."""
        abar = self.alphas_cumprod_float64()[-1].item()
        return abar / (1.0 - abar)

    def to(self, device: torch.device | str) -> NoiseSchedule:
        """A copy with every tensor on `device` (the schedule itself is left as it is)."""
        moved = copy.copy(self)
        for name in self._TENSORS:
            setattr(moved, name, getattr(self, name).to(device))
        return moved

    def __repr__(self) -> str:
        return (f"NoiseSchedule(steps={self.num_steps}, betas=[{self.betas[0].item():.3g}..{self.betas[-1].item():.3g}], "
                f"alphas_cumprod[-1]={self.alphas_cumprod[-1].item():.3g}, device={self.device})")

    def q_sample(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """x_t ~ q(x_t | x0): sqrt(abar_t) x0 + sqrt(1 - abar_t) noise."""
        return (_per_sample(self.sqrt_alphas_cumprod, t, x0) * x0
                + _per_sample(self.sqrt_one_minus_alphas_cumprod, t, x0) * noise)

    def predict_x0(self, x_t: Tensor, t: Tensor, eps: Tensor) -> Tensor:
        """Invert q_sample for a predicted noise: x0 = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)."""
        return (_per_sample(self.sqrt_recip_alphas_cumprod, t, x_t) * x_t
                - _per_sample(self.sqrt_recipm1_alphas_cumprod, t, x_t) * eps)

    def v_target(self, x0: Tensor, t: Tensor, noise: Tensor) -> Tensor:
        """v = sqrt(abar_t) noise - sqrt(1 - abar_t) x0, what a v-prediction network is trained on."""
        return (_per_sample(self.sqrt_alphas_cumprod, t, x0) * noise
                - _per_sample(self.sqrt_one_minus_alphas_cumprod, t, x0) * x0)

    def eps_from_v(self, x_t: Tensor, t: Tensor, v: Tensor) -> Tensor:
        """The noise a predicted v stands for: eps = sqrt(abar_t) v + sqrt(1 - abar_t) x_t."""
        return (_per_sample(self.sqrt_alphas_cumprod, t, x_t) * v
                + _per_sample(self.sqrt_one_minus_alphas_cumprod, t, x_t) * x_t)

    def posterior(self, x0: Tensor, x_t: Tensor, t: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """q(x_{t-1} | x_t, x0) = N(mean, variance): (mean, variance, clipped log variance).

        mean is (B, ...); variance and log variance are (B, 1, ..., 1) and broadcast against it."""
        mean = _per_sample(self.posterior_mean_coef1, t, x_t) * x0 + _per_sample(self.posterior_mean_coef2, t, x_t) * x_t
        return mean, _per_sample(self.posterior_variance, t, x_t), _per_sample(self.posterior_log_variance_clipped, t, x_t)


def linear_schedule(steps: int = 100, beta_start: float = 1e-4, beta_end: float = 1e-2) -> NoiseSchedule:
    """Betas evenly spaced from beta_start to beta_end (both included); SceneDiffuser's default."""
    if steps < 2:
        raise DiffusionError(f"a schedule needs at least 2 steps, got {steps}")
    if not 0 < beta_start < beta_end < 1:
        raise DiffusionError(f"need 0 < beta_start < beta_end < 1, got {beta_start}, {beta_end}")
    return NoiseSchedule(torch.linspace(beta_start, beta_end, steps, dtype=torch.float64))


def cosine_schedule(steps: int, s: float = 0.008, max_beta: float = 0.999) -> NoiseSchedule:
    """Nichol & Dhariwal (2021): abar(t) = f(t) / f(0), f(t) = cos^2((t/steps + s) / (1 + s) * pi/2).

    beta_t = 1 - abar(t+1) / abar(t), clipped to max_beta (the last step would otherwise be 1)."""
    if steps < 2:
        raise DiffusionError(f"a schedule needs at least 2 steps, got {steps}")
    if not 0 < max_beta < 1:
        raise DiffusionError(f"max_beta must lie in (0, 1), got {max_beta}")
    u = torch.arange(steps + 1, dtype=torch.float64) / steps
    f = torch.cos((u + s) / (1 + s) * (math.pi / 2)) ** 2
    betas = (1.0 - f[1:] / f[:-1]).clamp(max=max_beta)
    return NoiseSchedule(betas)


# --------------------------------------------------------------------------------------------------
# Classifier-free guidance


class _NotBatchable(Exception):
    pass


def _repeat_batch(condition: Any, batch: int) -> Any:
    """The condition for a doubled batch (every tensor concatenated with itself along dim 0).

    Understands tensors with the batch as dim 0, None, and mappings/lists/tuples of these. Any
    other leaf raises _NotBatchable (then both predictions are made by separate calls): whether a
    string or a list of them is shared or per sample cannot be told, so it is not guessed."""
    if condition is None:
        return None
    if isinstance(condition, Tensor):
        if condition.ndim == 0 or condition.shape[0] != batch:
            raise _NotBatchable
        return torch.cat([condition, condition], dim=0)
    if isinstance(condition, Mapping):
        return type(condition)({k: _repeat_batch(v, batch) for k, v in condition.items()})
    if isinstance(condition, (list, tuple)) and not hasattr(condition, "_fields"):
        return type(condition)(_repeat_batch(v, batch) for v in condition)
    raise _NotBatchable


def paired_condition(condition: Any, batch: int, device: torch.device | None = None) -> tuple[Any, Tensor]:
    """The condition for classifier-free guidance's doubled batch and its (2B,) drop mask: rows
    0..B-1 the batch's own condition, rows B..2B-1 the same with the condition dropped. Raises
    _NotBatchable for a condition `_repeat_batch` cannot double."""
    return _repeat_batch(condition, batch), torch.arange(2 * batch, device=device) >= batch


def _guidance_scale(scale: float) -> float:
    if not math.isfinite(scale):
        raise DiffusionError(f"the guidance scale must be finite, got {scale}")
    return float(scale)


def _guided_mix(eps_cond: Tensor, eps_uncond: Tensor, scale: float) -> Tensor:
    return eps_uncond + scale * (eps_cond - eps_uncond)


class ClassifierFreeGuidance:
    """An eps_model that mixes a network's conditional and unconditional predictions.

    eps = eps_uncond + scale * (eps_cond - eps_uncond); scale 1 is the plain conditional model
    (one call, no unconditional pass), scale 0 the unconditional one, scale > 1 extrapolates.

    The network contract: `network(x_t, t, condition, drop_condition=...)`, where drop_condition is
    either a bool (for the whole batch) or a (B,) bool tensor (per sample). Where it is True the
    network must ignore `condition` for that sample and use its learned null condition, exactly as
    in training with condition dropout (`diffusion_loss(..., condition_dropout=p)`).

    Both predictions come from one forward pass of batch 2B when the condition can be doubled
    along the batch: x_t and t are concatenated with themselves, every tensor in the condition
    (None, a tensor, or dicts/lists/tuples of them, all with the batch as dim 0) likewise, and
    drop_condition is the (2B,) tensor [False]*B + [True]*B; the first B outputs are taken as the
    conditional prediction, the last B as the unconditional one. For any other condition (or with
    `batch_calls=False`, to save memory) it makes two calls with drop_condition=False and True.
    """

    def __init__(self, eps_model: Callable[..., Tensor], scale: float, batch_calls: bool = True):
        self.eps_model = eps_model
        self.scale = _guidance_scale(scale)
        self.batch_calls = batch_calls

    def __repr__(self) -> str:
        return f"ClassifierFreeGuidance(scale={self.scale}, batch_calls={self.batch_calls})"

    def __call__(self, x_t: Tensor, t: Tensor, condition: Any) -> Tensor:
        if self.scale == 1.0:
            return self.eps_model(x_t, t, condition, drop_condition=False)
        batch = x_t.shape[0]
        try:
            if not self.batch_calls:
                raise _NotBatchable
            doubled, drop = paired_condition(condition, batch, x_t.device)
        except _NotBatchable:
            eps_cond = self.eps_model(x_t, t, condition, drop_condition=False)
            eps_uncond = self.eps_model(x_t, t, condition, drop_condition=True)
            return _guided_mix(eps_cond, eps_uncond, self.scale)
        eps = self.eps_model(torch.cat([x_t, x_t]), torch.cat([t, t]), doubled, drop_condition=drop)
        return _guided_mix(eps[:batch], eps[batch:], self.scale)


class PairedClassifierFreeGuidance:
    """Classifier-free guidance for a condition that holds both halves of the doubled batch
    already, its drop applied (`paired_condition`, then e.g. `PoseDenoiser.encode(doubled, drop)`):
    one call per step on [x_t; x_t], mixed as `ClassifierFreeGuidance` mixes. What the condition
    costs to prepare is then paid once per sampling run, not at every step."""

    def __init__(self, eps_model: Callable[..., Tensor], scale: float):
        self.eps_model = eps_model
        self.scale = _guidance_scale(scale)

    def __repr__(self) -> str:
        return f"PairedClassifierFreeGuidance(scale={self.scale})"

    def __call__(self, x_t: Tensor, t: Tensor, condition: Any) -> Tensor:
        batch = x_t.shape[0]
        eps = self.eps_model(torch.cat([x_t, x_t]), torch.cat([t, t]), condition)
        return _guided_mix(eps[:batch], eps[batch:], self.scale)


# --------------------------------------------------------------------------------------------------
# What the network predicts


class EpsilonFromV:
    """A v-prediction network as an eps_model: eps = sqrt(abar_t) v + sqrt(1 - abar_t) x_t.

    (From x_t = sqrt(abar) x0 + sqrt(1 - abar) eps and v = sqrt(abar) eps - sqrt(1 - abar) x0.)
    Keyword arguments (`drop_condition`) pass through, so `ClassifierFreeGuidance` can wrap it: the
    conversion is affine in v for a given x_t, so guiding v or eps is the same."""

    def __init__(self, v_model: Callable[..., Tensor], schedule: NoiseSchedule):
        self.v_model, self.schedule = v_model, schedule

    def __repr__(self) -> str:
        return f"EpsilonFromV({self.v_model!r})"

    def __call__(self, x_t: Tensor, t: Tensor, condition: Any, **kwargs) -> Tensor:
        if self.schedule.device != x_t.device:  # moved once, not at every step
            self.schedule = self.schedule.to(x_t.device)
        return self.schedule.eps_from_v(x_t, t, self.v_model(x_t, t, condition, **kwargs))


# --------------------------------------------------------------------------------------------------
# Physics guidance


class PhysicsGuidance:
    """Guidance by a differentiable per-sample objective (lower is better), SceneDiffuser-style.

    `objective(x) -> (B,)` losses for x of the sampled shape (B, ...) (e.g. penetration + contact
    of the decoded bodies). Calling the guidance returns `scale * clip(d objective / d x)`, the
    gradient clipped element-wise to [-clip, clip]. The samplers then set
        mean <- mean - variance * guidance(mean, t)
    with the step's posterior variance, before adding the step's noise. This is SceneDiffuser's
    `Optimizer.gradient` with its default scale_type 'normal' (models/optimizer/pose_in_scene.py:
    the gradient of -loss, clipped by value to [-0.1, 0.1], times `scale * variance`, added to the
    model mean in models/dm/ddpm.py `p_sample`). Its defaults are scale 1, clip 0.1.

    Difference: SceneDiffuser's loss is a mean over the batch, so its per-sample gradient shrinks
    with the batch size; here the per-sample losses are summed, so each sample gets the gradient of
    its own loss, independent of the batch size.

    The gradient is taken with autograd inside `torch.enable_grad()`, so guidance works while the
    sampler runs under `torch.no_grad()`; the result is detached.
    """

    def __init__(self, objective: Callable[[Tensor], Tensor], scale: float = 1.0, clip: float = 0.1):
        if not (math.isfinite(scale) and scale >= 0):
            raise DiffusionError(f"the physics guidance scale must be finite and >= 0, got {scale}")
        if not clip > 0:
            raise DiffusionError(f"the gradient clip must be > 0, got {clip}")
        self.objective = objective
        self.scale = float(scale)
        self.clip = float(clip)

    def gradient(self, x: Tensor) -> Tensor:
        """d objective / d x, unclipped and unscaled (detached)."""
        with torch.enable_grad():
            x_in = x.detach().requires_grad_(True)
            loss = self.objective(x_in)
            if loss.shape != (x.shape[0],):
                raise ValueError(f"the objective must return per-sample losses of shape ({x.shape[0]},), "
                                 f"got {tuple(loss.shape)}")
            (grad,) = torch.autograd.grad(loss.sum(), x_in)
        return grad.detach()

    def __call__(self, x_mean: Tensor, t: Tensor) -> Tensor:
        return self.scale * self.gradient(x_mean).clamp(-self.clip, self.clip)


class LowNoiseGuidance:
    """A guidance that acts only at steps whose alphas_cumprod is at least `min_alpha_cumprod`.

    The objective is computed on the decoded step mean, which is a body only while the sample is
    mostly signal. SceneDiffuser's schedule never leaves that regime (alphas_cumprod >= 0.60 at
    every step), but a schedule that reaches noise spends most of its steps where the decoded
    mean is noise and the gradient pushes it anywhere (docs/results.md, 2026-12-17). Elsewhere it
    returns zeros without calling the wrapped guidance. Samplers call guidance with one t for the
    whole batch, so the test is made on the batch's first step.
    """

    def __init__(self, guidance: Guidance, schedule: NoiseSchedule, min_alpha_cumprod: float):
        if not 0.0 <= min_alpha_cumprod <= 1.0:
            raise DiffusionError(f"min_alpha_cumprod must lie in [0, 1], got {min_alpha_cumprod}")
        self.guidance = guidance
        self.alphas_cumprod = schedule.alphas_cumprod_float64()
        self.min_alpha_cumprod = float(min_alpha_cumprod)

    def __repr__(self) -> str:
        return f"LowNoiseGuidance({self.guidance!r}, min_alpha_cumprod={self.min_alpha_cumprod})"

    def __call__(self, x_mean: Tensor, t: Tensor) -> Tensor:
        if self.alphas_cumprod[int(t.reshape(-1)[0])].item() < self.min_alpha_cumprod:
            return torch.zeros_like(x_mean)
        return self.guidance(x_mean, t)


# --------------------------------------------------------------------------------------------------
# Samplers


@dataclass
class SampleResult:
    """x0: (B, ...) the samples. trajectory: x after every sampling step (detached, on the CPU;
    the last entry equals x0), or None when not recorded."""

    x0: Tensor
    trajectory: list[Tensor] | None = None


def _clip(x0: Tensor, clip_x0: tuple[float, float] | None) -> Tensor:
    return x0 if clip_x0 is None else x0.clamp(clip_x0[0], clip_x0[1])


def check_temperature(temperature: float) -> float:
    """`temperature` as a float, or a DiffusionError unless it is a finite number > 0."""
    if isinstance(temperature, bool) or not isinstance(temperature, (int, float)) or not (
            math.isfinite(temperature) and temperature > 0):
        raise DiffusionError(f"the sampling temperature must be finite and > 0, got {temperature}")
    return float(temperature)


def check_temperatures(temperature: float | Tensor) -> float | Tensor:
    """A sampler's temperature: a number (`check_temperature`) or a float32 tensor of them, one
    per entry of a sample, each finite and > 0."""
    if not isinstance(temperature, Tensor):
        return check_temperature(temperature)
    values = temperature.detach().float()
    if values.numel() == 0 or not bool((values.isfinite() & (values > 0)).all()):
        raise DiffusionError(f"the sampling temperatures must be finite and > 0, got {temperature}")
    return values


def _describe_temperature(temperature: float | Tensor) -> str:
    if isinstance(temperature, Tensor):
        return f"per entry {tuple(temperature.shape)} in [{temperature.min().item():g}, {temperature.max().item():g}]"
    return f"{temperature:g}"


def _broadcasts_to(part: Sequence[int], shape: Sequence[int]) -> bool:
    try:
        return torch.broadcast_shapes(tuple(part), tuple(shape)) == tuple(shape)
    except RuntimeError:
        return False


def _check_clip_range(clip_x0: tuple[float, float] | None) -> tuple[float, float] | None:
    if clip_x0 is None:
        return None
    low, high = (float(v) for v in clip_x0)
    if not low < high:
        raise DiffusionError(f"clip_x0 must be (low, high) with low < high, got {clip_x0}")
    return low, high


class Sampler(ABC):
    """The loop shared by the samplers: start from noise, apply `_step` once per planned step.

    A sampler plans its steps (`_plan`, one entry per step, plain Python numbers so the loop does
    not synchronise with an accelerator) and implements `_step` for one entry.

    `temperature` scales every noise the sampler draws (`_noise`): the starting x_T and each step's
    added noise (for deterministic DDIM only x_T; a starting `noise` given to `sample` is used as
    given), as in reduced-temperature sampling of flows (Kingma & Dhariwal 2018, Glow). Below 1 it
    trades spread for typicality: a model whose distribution is wider than the data's lands nearer
    the data, and its samples cover it better (docs/results.md, 2026-12-17 20:39). 1 is the model's own
    distribution. A tensor of temperatures, broadcast against one sample's shape (e.g. (T, D), one
    per token entry), cools some entries and not others: the pose model keeps the body's
    translation at its own spread and cools the rotations and shape (`PoseDiffusion.sampling_temperature`)."""

    schedule: NoiseSchedule
    temperature: float | Tensor = 1.0

    @property
    @abstractmethod
    def timesteps(self) -> Tensor:
        """The schedule steps visited, in sampling order (descending), as a long tensor."""

    @abstractmethod
    def _plan(self) -> list[Any]:
        """One entry per sampling step (plain Python numbers)."""

    @abstractmethod
    def _step(self, eps_model: EpsModel, x: Tensor, entry: Any, condition: Any,
              generator: torch.Generator | None, guidance: Guidance | None) -> Tensor:
        """x after the step of `entry`."""

    def _noise(self, shape: Sequence[int], generator: torch.Generator | None, device: torch.device) -> Tensor:
        """Standard normal noise at the sampler's temperature (per entry where it is a tensor)."""
        temperature = self.temperature
        if isinstance(temperature, Tensor):
            temperature = temperature.to(device)
        return temperature * _randn(shape, generator, device)

    def _predict(self, eps_model: EpsModel, x: Tensor, t: Tensor, condition: Any) -> Tensor:
        eps = eps_model(x, t, condition)
        if eps.shape != x.shape:
            raise ValueError(f"eps_model returned shape {tuple(eps.shape)} for x of shape {tuple(x.shape)}")
        # Keep the sampler's state float32 even when the network runs under bf16 autocast.
        return eps.to(x.dtype)

    @torch.no_grad()
    def sample(self, eps_model: EpsModel, shape: Sequence[int], condition: Any = None,
               generator: torch.Generator | None = None, guidance: Guidance | None = None,
               record_trajectory: bool = False, noise: Tensor | None = None) -> SampleResult:
        """Draw samples of `shape` (B, ...) on the schedule's device.

        noise: the starting x_T, used as given (default: drawn from `generator` and scaled by the
        temperature; the generator also draws each step's noise). Runs under no_grad; guidance
        takes its own gradients."""
        shape = tuple(int(n) for n in shape)
        device = self.schedule.device
        if isinstance(self.temperature, Tensor) and not _broadcasts_to(self.temperature.shape, shape):
            raise DiffusionError(f"temperatures of shape {tuple(self.temperature.shape)} do not broadcast "
                                 f"against samples of shape {shape}")
        if noise is None:
            x = self._noise(shape, generator, device)
        else:
            if tuple(noise.shape) != shape:
                raise ValueError(f"noise has shape {tuple(noise.shape)}, expected {shape}")
            x = noise.to(device=device, dtype=torch.float32)
        trajectory: list[Tensor] | None = [] if record_trajectory else None
        for entry in self._plan():
            x = self._step(eps_model, x, entry, condition, generator, guidance)
            if trajectory is not None:
                trajectory.append(x.detach().cpu())
        return SampleResult(x0=x, trajectory=trajectory)


class DDPMSampler(Sampler):
    """Ancestral sampling over every schedule step (Ho et al. 2020, as SceneDiffuser's p_sample).

    x_{t-1} = mean(x0_hat, x_t) [- variance * guidance(mean, t)] + sqrt(beta-tilde_t) z, no noise at
    t = 0, where x0_hat comes from the predicted noise and is clipped to `clip_x0` if given."""

    def __init__(self, schedule: NoiseSchedule, clip_x0: tuple[float, float] | None = None,
                 temperature: float | Tensor = 1.0):
        self.schedule = schedule
        self.clip_x0 = _check_clip_range(clip_x0)
        self.temperature = check_temperatures(temperature)

    def __repr__(self) -> str:
        return (f"DDPMSampler(steps={self.schedule.num_steps}, clip_x0={self.clip_x0}, "
                f"temperature={_describe_temperature(self.temperature)})")

    @property
    def timesteps(self) -> Tensor:
        return torch.arange(self.schedule.num_steps - 1, -1, -1, device=self.schedule.device)

    def _plan(self) -> list[int]:
        return list(range(self.schedule.num_steps - 1, -1, -1))

    def _step(self, eps_model, x, step, condition, generator, guidance):
        t = torch.full((x.shape[0],), step, dtype=torch.long, device=x.device)
        eps = self._predict(eps_model, x, t, condition)
        x0 = _clip(self.schedule.predict_x0(x, t, eps), self.clip_x0)
        mean, variance, log_variance = self.schedule.posterior(x0, x, t)
        if step == 0:
            return mean  # beta-tilde_0 = 0: no noise, and guidance would not move the mean
        if guidance is not None:
            mean = mean - variance * guidance(mean, t)
        return mean + (0.5 * log_variance).exp() * self._noise(x.shape, generator, x.device)


@dataclass(frozen=True)
class _DDIMStep:
    t: int
    alpha_cumprod: float
    alpha_cumprod_prev: float
    jump_variance: float
    # (step, variance) of each guidance push: (t, jump_variance), or with `guidance_per_step` each
    # schedule step the jump spans (t, t-1, ..., t'+1) with its own beta-tilde
    guidance_steps: tuple[tuple[int, float], ...]
    sigma: float


class DDIMSampler(Sampler):
    """DDIM (Song et al. 2021) over `steps` evenly spaced schedule steps, from T-1 down to 0.

    With a = alphas_cumprod at the current step t and a' at the next visited step (1 after step 0):
        x0_hat = predict_x0(x_t, eps)            (clipped to clip_x0 if given; eps then re-derived)
        sigma^2 = eta^2 (1 - a') / (1 - a) (1 - a / a')                        (eq. 16)
        x_prev = sqrt(a') x0_hat + sqrt(1 - a' - sigma^2) eps + sigma z       (eq. 12)
    eta = 0 is deterministic given the starting noise; eta = 1 with every step visited is DDPM
    (sigma^2 is then the DDPM posterior variance beta-tilde).

    Physics guidance moves the deterministic part by `-variance * guidance(mean, t)`, with variance
    the beta-tilde of the jump t -> t' ((1 - a') / (1 - a) (1 - a / a'), i.e. sigma^2 at eta = 1),
    whatever eta is: so the guidance strength does not depend on eta, and with every step and
    eta = 1 guided DDIM is guided DDPM. The last jump (to a' = 1) has variance 0: no guidance.

    `guidance_per_step`: push instead once for each schedule step s the jump spans (t, t-1, ...,
    t'+1), by `-variance_s * guidance(mean, s)` with variance_s that step's beta-tilde, each at the
    mean the push before moved: what guided DDPM pushes over those steps, its gradient taken anew
    each time, at any number of steps (with every step visited it is the same as one push per
    jump). It costs a gradient per schedule step that the guidance acts on. Why: with one push
    per jump, 50 of the shipped model's 100 steps guided much less than 100 (the plausible rate
    0.92 -> 0.83), and one push by the spanned steps' variances summed did no better; pushed per
    step, 50 steps guide as 100 do (docs/results.md, 2026-12-22 10:31).
    """

    def __init__(self, schedule: NoiseSchedule, steps: int = 20, eta: float = 0.0,
                 clip_x0: tuple[float, float] | None = None, temperature: float | Tensor = 1.0,
                 guidance_per_step: bool = False):
        if not 1 <= steps <= schedule.num_steps:
            raise DiffusionError(f"DDIM steps must lie in [1, {schedule.num_steps}] (the schedule's steps), got {steps}")
        if not (math.isfinite(eta) and eta >= 0):
            raise DiffusionError(f"DDIM eta must be finite and >= 0, got {eta}")
        self.schedule = schedule
        self.steps = int(steps)
        self.eta = float(eta)
        self.clip_x0 = _check_clip_range(clip_x0)
        self.temperature = check_temperatures(temperature)
        self.guidance_per_step = bool(guidance_per_step)

    def __repr__(self) -> str:
        return (f"DDIMSampler(steps={self.steps}/{self.schedule.num_steps}, eta={self.eta}, clip_x0={self.clip_x0}, "
                f"temperature={_describe_temperature(self.temperature)}, guidance_per_step={self.guidance_per_step})")

    def _steps_ascending(self) -> list[int]:
        # round(i (T-1) / (steps-1)), i = 0..steps-1, in integer arithmetic (round half up): the
        # spacing is >= 1, so the steps are distinct; the first is 0, the last T-1.
        last = self.schedule.num_steps - 1
        if self.steps == 1:
            return [last]
        return [(2 * i * last + self.steps - 1) // (2 * (self.steps - 1)) for i in range(self.steps)]

    @property
    def timesteps(self) -> Tensor:
        return torch.tensor(self._steps_ascending()[::-1], dtype=torch.long, device=self.schedule.device)

    def _plan(self) -> list[_DDIMStep]:
        steps = self._steps_ascending()[::-1]
        # 1 - a / a' is a small difference of products near 1, which the stored float32
        # alphas_cumprod would give only to ~1e-3 relative.
        abar = self.schedule.alphas_cumprod_float64().tolist() + [1.0]  # abar[-1]: after step 0

        def variance(t: int, t_next: int) -> float:  # beta-tilde of the jump t -> t_next (-1: the end)
            return max((1.0 - abar[t_next]) / (1.0 - abar[t]) * (1.0 - abar[t] / abar[t_next]), 0.0)

        plan = []
        for index, t in enumerate(steps):
            t_next = steps[index + 1] if index + 1 < len(steps) else -1
            jump_variance = variance(t, t_next)
            pushes = (tuple((s, variance(s, s - 1)) for s in range(t, t_next, -1)) if self.guidance_per_step
                      else ((t, jump_variance),))
            plan.append(_DDIMStep(t, abar[t], abar[t_next], jump_variance, pushes, self.eta * math.sqrt(jump_variance)))
        return plan

    @property
    def sigmas(self) -> Tensor:
        """The noise std of each step, in sampling order (eq. 16)."""
        return torch.tensor([entry.sigma for entry in self._plan()], device=self.schedule.device)

    @property
    def jump_variances(self) -> Tensor:
        """beta-tilde of each jump t -> t' (sigma^2 at eta = 1), in sampling order."""
        return torch.tensor([entry.jump_variance for entry in self._plan()], device=self.schedule.device)

    @property
    def guidance_steps(self) -> list[tuple[tuple[int, float], ...]]:
        """Per jump, in sampling order: the (step, variance) of each of its guidance pushes."""
        return [entry.guidance_steps for entry in self._plan()]

    def _step(self, eps_model, x, entry: _DDIMStep, condition, generator, guidance):
        t = torch.full((x.shape[0],), entry.t, dtype=torch.long, device=x.device)
        eps = self._predict(eps_model, x, t, condition)
        x0 = self.schedule.predict_x0(x, t, eps)
        if self.clip_x0 is not None:
            # Re-derive eps from the clipped x0 so the pair stays consistent with x_t.
            x0 = _clip(x0, self.clip_x0)
            eps = (x - math.sqrt(entry.alpha_cumprod) * x0) / math.sqrt(1.0 - entry.alpha_cumprod)
        direction = math.sqrt(max(1.0 - entry.alpha_cumprod_prev - entry.sigma**2, 0.0))
        mean = math.sqrt(entry.alpha_cumprod_prev) * x0 + direction * eps
        if guidance is not None:
            for step, variance in entry.guidance_steps:
                if variance > 0:
                    mean = mean - variance * guidance(mean, torch.full_like(t, step))
        if entry.sigma > 0:
            mean = mean + entry.sigma * self._noise(x.shape, generator, x.device)
        return mean


# --------------------------------------------------------------------------------------------------
# Training loss


def _check_prediction(prediction: str) -> None:
    if prediction not in PREDICTIONS:
        raise DiffusionError(f"unknown prediction {prediction!r}; choose one of {', '.join(PREDICTIONS)}")


@dataclass
class DenoisingStep:
    """One training step's noising and the network's output: x_t = q_sample(x0, t, noise)."""

    x_t: Tensor
    t: Tensor
    noise: Tensor
    output: Tensor

    def predicted_x0(self, schedule: NoiseSchedule, prediction: str = "epsilon") -> Tensor:
        """The x0 the network's output stands for (differentiable)."""
        _check_prediction(prediction)
        eps = self.output if prediction == "epsilon" else schedule.eps_from_v(self.x_t, self.t, self.output)
        return schedule.predict_x0(self.x_t, self.t, eps)


def denoising_step(eps_model: Callable[..., Tensor], schedule: NoiseSchedule, x0: Tensor, condition: Any,
                   generator: torch.Generator | None = None, condition_dropout: float = 0.0, *,
                   t: Tensor | None = None, noise: Tensor | None = None, drop: Tensor | None = None) -> DenoisingStep:
    """Noise x0 at uniformly drawn steps and run the network on it (`diffusion_loss`'s arguments)."""
    if not 0.0 <= condition_dropout <= 1.0:
        raise DiffusionError(f"condition_dropout must lie in [0, 1], got {condition_dropout}")
    batch = x0.shape[0]
    device = x0.device
    if t is None and generator is None:
        t = torch.randint(0, schedule.num_steps, (batch,), device=device)
    elif t is None:
        t = torch.randint(0, schedule.num_steps, (batch,), generator=generator, device=generator.device).to(device)
    if noise is None:
        noise = _randn(x0.shape, generator, device).to(x0.dtype)
    x_t = schedule.q_sample(x0, t, noise)
    if drop is None and condition_dropout > 0:
        drop = _rand((batch,), generator, device) < condition_dropout
    if drop is not None:
        output = eps_model(x_t, t, condition, drop_condition=drop)
    else:
        output = eps_model(x_t, t, condition)
    if output.shape != x0.shape:
        raise ValueError(f"the network returned shape {tuple(output.shape)} for x of shape {tuple(x0.shape)}")
    return DenoisingStep(x_t, t, noise, output)


def prediction_loss(step: DenoisingStep, schedule: NoiseSchedule, x0: Tensor, mask: Tensor | None = None,
                    prediction: str = "epsilon") -> Tensor:
    """The (masked) MSE of a step's output against its target: the noise, or v."""
    _check_prediction(prediction)
    target = step.noise if prediction == "epsilon" else schedule.v_target(x0, step.t, step.noise)
    squared_error = (step.output.float() - target.float()) ** 2
    if mask is None:
        return squared_error.mean()
    if tuple(mask.shape) != tuple(x0.shape[:mask.ndim]):
        raise ValueError(f"mask shape {tuple(mask.shape)} must match the leading dims of x0 {tuple(x0.shape)}")
    weights = mask.to(device=x0.device, dtype=squared_error.dtype)
    weights = weights.reshape(*mask.shape, *([1] * (x0.ndim - mask.ndim))).expand_as(squared_error)
    # An all-zero mask gives 0 (not NaN), keeping the graph for a batch without valid entries.
    return (squared_error * weights).sum() / weights.sum().clamp(min=1e-12)


def diffusion_loss(eps_model: Callable[..., Tensor], schedule: NoiseSchedule, x0: Tensor, condition: Any,
                   generator: torch.Generator | None = None, mask: Tensor | None = None,
                   condition_dropout: float = 0.0, *, t: Tensor | None = None, noise: Tensor | None = None,
                   drop: Tensor | None = None, prediction: str = "epsilon") -> Tensor:
    """The MSE of the network's prediction at uniformly drawn steps: of the noise (`prediction=
    "epsilon"`, DDPM's simple loss, SceneDiffuser's 'l2') or of v (`"v"`, module docstring).

    mask: weights (bool or float) over the leading dims of x0 (e.g. (B, T) tokens of (B, T, D)
    data, or all of x0's dims); the loss is the weighted mean of the squared errors.
    condition_dropout: the probability of dropping each sample's condition, for classifier-free
    guidance; when > 0 the model is called with `drop_condition` a (B,) bool tensor.
    t, noise, drop: the steps, noise and dropped conditions to use instead of drawing them (data
    parallel training draws them for the global batch so that any split gives the same loss).
    """
    step = denoising_step(eps_model, schedule, x0, condition, generator, condition_dropout, t=t, noise=noise, drop=drop)
    return prediction_loss(step, schedule, x0, mask, prediction)
