"""Diffusion schedules, samplers and guidance against closed forms.

The sampler tests use Gaussian data N(MU, S^2) (per element), for which the optimal noise
predictor is known exactly: x_t ~ N(sqrt(abar) MU, abar S^2 + 1 - abar), so
E[eps | x_t] = (x_t - sqrt(abar) MU) sqrt(1 - abar) / (abar S^2 + 1 - abar). With it every sampler
is an affine map plus Gaussian noise, so the distribution of its output can also be propagated
exactly (mean and variance) to compare the Monte Carlo statistics with.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from chairs_gen.models.diffusion import (
    ClassifierFreeGuidance,
    DDIMSampler,
    DDPMSampler,
    DiffusionError,
    EpsilonFromV,
    LowNoiseGuidance,
    NoiseSchedule,
    PhysicsGuidance,
    cosine_schedule,
    diffusion_loss,
    linear_schedule,
)

MU, S = 0.7, 0.4
SHAPE = (20000, 4)  # 80k independent scalar samples: the mean's standard error is ~S / 283


def gaussian_v_oracle(schedule: NoiseSchedule, mu: float = MU, s: float = S):
    """E[v | x_t] for v = sqrt(abar) eps - sqrt(1 - abar) x0, from Gaussian conditioning:
    E[x0 | x_t] = mu + sqrt(abar) s^2 (x_t - sqrt(abar) mu) / (abar s^2 + 1 - abar)."""
    abar = schedule.alphas_cumprod.double()
    eps_oracle = gaussian_oracle(schedule, mu, s)

    def v_model(x_t, t, condition, **kwargs):
        a = abar[t].reshape(-1, *([1] * (x_t.ndim - 1)))
        x0 = mu + a.sqrt() * s**2 * (x_t.double() - a.sqrt() * mu) / (a * s**2 + 1 - a)
        return (a.sqrt() * eps_oracle(x_t, t, condition).double() - (1 - a).sqrt() * x0).float()

    return v_model


def gaussian_oracle(schedule: NoiseSchedule, mu: float = MU, s: float = S):
    abar = schedule.alphas_cumprod.double()

    def eps_model(x_t, t, condition, **kwargs):
        a = abar[t].reshape(-1, *([1] * (x_t.ndim - 1)))
        return ((x_t.double() - a.sqrt() * mu) * (1 - a).sqrt() / (a * s**2 + 1 - a)).float()

    return eps_model


def _abar64(schedule: NoiseSchedule) -> np.ndarray:
    return np.cumprod(1.0 - schedule.betas.double().numpy())


def exact_output_moments(schedule: NoiseSchedule, visited: list[int], eta: float,
                         temperature: float = 1.0) -> tuple[float, float]:
    """Mean and std of a DDIM/DDPM sampler's output for the Gaussian oracle, propagated exactly.

    Written from the DDIM paper's generalised update with x0_hat = E[x0 | x_t] taken from Gaussian
    conditioning (not from the library's eps -> x0 conversion): x_prev = sqrt(a') x0_hat +
    sqrt(1 - a' - sigma^2) eps_hat + temperature sigma z, from x_T ~ N(0, temperature^2). DDPM is
    eta = 1 over every step."""
    abar = _abar64(schedule)
    mean, var = 0.0, temperature**2
    for i, t in enumerate(visited):
        a = abar[t]
        a_prev = abar[visited[i + 1]] if i + 1 < len(visited) else 1.0
        gain_x0 = math.sqrt(a) * S**2 / (a * S**2 + 1 - a)  # x0_hat = MU + gain_x0 (x_t - sqrt(a) MU)
        sigma2 = eta**2 * (1 - a_prev) / (1 - a) * (1 - a / a_prev)
        c_x0, c_eps = math.sqrt(a_prev), math.sqrt(max(1 - a_prev - sigma2, 0.0))
        # eps_hat = (x_t - sqrt(a) x0_hat) / sqrt(1 - a); collect x_prev = slope * x_t + offset
        slope = c_x0 * gain_x0 + c_eps * (1 - math.sqrt(a) * gain_x0) / math.sqrt(1 - a)
        offset = (c_x0 - c_eps * math.sqrt(a) / math.sqrt(1 - a)) * MU * (1 - math.sqrt(a) * gain_x0)
        mean, var = slope * mean + offset, slope**2 * var + temperature**2 * sigma2
    return mean, math.sqrt(var)


def assert_moments(x: torch.Tensor, mean: float, std: float):
    standard_error = std / math.sqrt(x.numel())
    assert abs(x.mean().item() - mean) < 5 * standard_error + 1e-4, (x.mean().item(), mean)
    assert abs(x.std().item() / std - 1) < 0.02, (x.std().item(), std)


# ------------------------------------------------------------------------------------------------
# schedules


def test_linear_schedule_values():
    schedule = linear_schedule()
    betas = schedule.betas.double().numpy()
    assert schedule.num_steps == 100
    assert betas[0] == pytest.approx(1e-4, rel=1e-6) and betas[-1] == pytest.approx(1e-2, rel=1e-6)
    np.testing.assert_allclose(np.diff(betas), (1e-2 - 1e-4) / 99, rtol=1e-4)
    np.testing.assert_allclose(schedule.alphas.numpy(), 1 - betas, rtol=1e-6)
    abar = np.cumprod(1 - np.linspace(1e-4, 1e-2, 100))
    np.testing.assert_allclose(schedule.alphas_cumprod.numpy(), abar, rtol=1e-6)
    np.testing.assert_allclose(schedule.alphas_cumprod_prev.numpy(), np.concatenate([[1.0], abar[:-1]]), rtol=1e-6)
    np.testing.assert_allclose(schedule.sqrt_alphas_cumprod.numpy() ** 2, abar, rtol=1e-5)
    np.testing.assert_allclose(schedule.sqrt_one_minus_alphas_cumprod.numpy() ** 2, 1 - abar, rtol=1e-5)
    for name in NoiseSchedule._TENSORS:
        assert getattr(schedule, name).dtype == torch.float32, name
    # SceneDiffuser's default does not reach noise: abar_T = prod(1 - beta) ~ 0.60
    assert schedule.alphas_cumprod[-1].item() == pytest.approx(0.6025, abs=1e-3)


def test_terminal_snr_is_what_q_keeps_at_the_last_step():
    for schedule in (linear_schedule(), linear_schedule(100, 1e-4, 0.2), cosine_schedule(100)):
        abar = float(np.prod(1.0 - schedule.betas.double().numpy()))
        assert schedule.terminal_snr == pytest.approx(abar / (1.0 - abar), rel=1e-9)
    assert linear_schedule().terminal_snr == pytest.approx(1.516, abs=1e-3)  # SceneDiffuser's: 0.78 x0 + 0.63 noise
    assert linear_schedule(100, 1e-4, 0.2).terminal_snr < 1e-4


def test_sampling_from_noise_is_biased_where_the_schedule_keeps_signal():
    """With the exact noise predictor, samplers that start from N(0, 1) reach the data only if
    q(x_T | x0) is N(0, 1) too. SceneDiffuser's schedule keeps SNR 1.5 at T: its samples are
    pulled 43 % of the way from the data's mean towards 0 (the tokens' training mean); the same
    100 linear steps up to beta 0.2 (DDPM's 1,000-step schedule, time-rescaled) land on it."""
    for steps in (20, 100):
        flawed, fixed = linear_schedule(), linear_schedule(100, 1e-4, 0.2)
        mean, std = exact_output_moments(flawed, DDIMSampler(flawed, steps).timesteps.tolist(), eta=0.0)
        assert abs(mean - MU) > 0.4 * MU and std > 1.3 * S
        mean, std = exact_output_moments(fixed, DDIMSampler(fixed, steps).timesteps.tolist(), eta=0.0)
        assert abs(mean - MU) < 0.002 and abs(std / S - 1) < 0.2
    x = DDIMSampler(fixed, 20).sample(gaussian_oracle(fixed), SHAPE, None, generator=torch.Generator().manual_seed(3)).x0
    assert_moments(x, *exact_output_moments(fixed, DDIMSampler(fixed, 20).timesteps.tolist(), eta=0.0))


def test_cosine_schedule_matches_closed_form():
    steps, s = 50, 0.008
    schedule = cosine_schedule(steps, s=s, max_beta=0.999)
    f = np.cos((np.arange(steps + 1) / steps + s) / (1 + s) * np.pi / 2) ** 2
    closed_form = f[1:] / f[0]  # abar after steps 0..T-1
    betas = schedule.betas.double().numpy()
    clipped = betas >= 0.999 - 1e-6
    assert clipped[-1] and not clipped[:-1].any()  # only the last step (f(T) = 0) needs the clip
    np.testing.assert_allclose(schedule.alphas_cumprod.numpy()[:-1], closed_form[:-1], rtol=1e-5)
    assert schedule.alphas_cumprod[-1].item() == pytest.approx(closed_form[-2] * 0.001, rel=1e-4)
    np.testing.assert_allclose(schedule.alphas_cumprod.numpy(), np.cumprod(1 - betas), rtol=1e-4)  # float32 betas


def test_bad_schedules_are_rejected():
    with pytest.raises(DiffusionError):
        linear_schedule(1)
    with pytest.raises(DiffusionError):
        linear_schedule(10, 1e-2, 1e-4)
    with pytest.raises(DiffusionError):
        NoiseSchedule(torch.tensor([0.1, 1.0]))
    with pytest.raises(DiffusionError, match=r"\[1, 100\]"):
        DDIMSampler(linear_schedule(), steps=101)


def test_schedule_to_device_copies():
    schedule = linear_schedule(10)
    moved = schedule.to("cpu")
    assert moved is not schedule and moved.device.type == "cpu"
    assert torch.equal(moved.posterior_variance, schedule.posterior_variance)


# ------------------------------------------------------------------------------------------------
# forward process and posterior


def test_q_sample_moments_and_broadcasting():
    schedule = linear_schedule()
    generator = torch.Generator().manual_seed(1)
    steps = torch.tensor([0, 37, 99])
    n = 30000
    t = steps.repeat(n)  # (3n,)
    x0 = torch.tensor([[0.5, -1.0], [2.0, 0.0], [0.3, 1.5]]).expand(3 * n, 3, 2)  # (B, 3, 2)
    noise = torch.randn(x0.shape, generator=generator)
    x_t = schedule.q_sample(x0, t, noise)
    assert x_t.shape == x0.shape
    abar = _abar64(schedule)
    for i, step in enumerate(steps.tolist()):
        group = x_t[i::3]  # every third sample has this step
        expected_mean = math.sqrt(abar[step]) * x0[0].double()
        np.testing.assert_allclose(group.double().mean(0), expected_mean, atol=5 * math.sqrt((1 - abar[step]) / n))
        np.testing.assert_allclose(group.double().var(0), np.full((3, 2), 1 - abar[step]), rtol=0.06)


def test_predict_x0_inverts_q_sample():
    schedule = cosine_schedule(100)
    generator = torch.Generator().manual_seed(2)
    x0 = torch.randn(64, 5, 3, generator=generator)
    t = torch.randint(0, 99, (64,), generator=generator)  # the last cosine step is ~pure noise
    noise = torch.randn(x0.shape, generator=generator)
    x_t = schedule.q_sample(x0, t, noise)
    torch.testing.assert_close(schedule.predict_x0(x_t, t, noise), x0, atol=2e-4, rtol=1e-4)


def test_eps_from_v_recovers_the_noise_of_v_target_at_every_step():
    # every step of the recipe's schedule, the last (abar 2e-5) included: v carries x0 and the noise
    schedule = linear_schedule(100, 1e-4, 0.2)
    generator = torch.Generator().manual_seed(3)
    x0 = torch.randn(200, 5, generator=generator)
    t = torch.arange(200) % 100
    noise = torch.randn(x0.shape, generator=generator)
    x_t = schedule.q_sample(x0, t, noise)
    torch.testing.assert_close(schedule.eps_from_v(x_t, t, schedule.v_target(x0, t, noise)), noise,
                               atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("make_schedule", [linear_schedule, lambda: cosine_schedule(40)])
def test_posterior_equals_gaussian_conditioning(make_schedule):
    """q(x_{t-1} | x_t, x0) from the joint of (x_{t-1}, x_t) given x0:
    x_{t-1} ~ N(sqrt(abar_{t-1}) x0, 1 - abar_{t-1}), x_t = sqrt(alpha_t) x_{t-1} + sqrt(beta_t) n."""
    schedule = make_schedule()
    steps = schedule.num_steps
    betas = schedule.betas.double().numpy()
    abar = np.cumprod(1 - betas)
    abar_prev = np.concatenate([[1.0], abar[:-1]])
    var_prev = 1 - abar_prev
    cov = np.sqrt(1 - betas) * var_prev  # Cov(x_{t-1}, x_t)
    var_t = (1 - betas) * var_prev + betas
    np.testing.assert_allclose(var_t, 1 - abar, rtol=1e-10)  # the marginal is consistent

    generator = torch.Generator().manual_seed(3)
    t = torch.arange(steps)
    x0 = torch.randn(steps, 2, 3, generator=generator)
    x_t = torch.randn(steps, 2, 3, generator=generator)
    mean, variance, log_variance = schedule.posterior(x0, x_t, t)
    assert mean.shape == (steps, 2, 3) and variance.shape == (steps, 1, 1)

    gain = (cov / var_t)[:, None, None]
    expected_mean = (np.sqrt(abar_prev)[:, None, None] * x0.double().numpy()
                     + gain * (x_t.double().numpy() - np.sqrt(abar)[:, None, None] * x0.double().numpy()))
    expected_variance = var_prev - cov**2 / var_t
    np.testing.assert_allclose(mean.numpy(), expected_mean, atol=1e-5, rtol=1e-5)
    np.testing.assert_allclose(variance.flatten().numpy(), expected_variance, atol=1e-9, rtol=1e-5)
    assert variance[0].item() == 0.0 and torch.equal(mean[0], x0[0])
    # the clipped log variance: log beta-tilde, with t = 0 (variance 0) taking t = 1's value
    np.testing.assert_allclose(log_variance.flatten().numpy()[1:], np.log(expected_variance[1:]), rtol=1e-5)
    assert log_variance[0].item() == pytest.approx(np.log(expected_variance[1]), rel=1e-5)


def test_bad_t_shape_is_rejected():
    schedule = linear_schedule()
    with pytest.raises(ValueError, match="t must have shape"):
        schedule.q_sample(torch.zeros(4, 3), torch.zeros(3, dtype=torch.long), torch.zeros(4, 3))


# ------------------------------------------------------------------------------------------------
# samplers with the exact eps of Gaussian data


def test_exact_propagation_reaches_the_data_on_a_schedule_that_reaches_noise():
    """The test's reference itself: on the cosine schedule the exact samplers land near N(MU, S^2)
    (the remaining std gap is the known time discretisation error, largest for few DDIM steps)."""
    schedule = cosine_schedule(100)
    for visited, eta, std_tolerance in [(list(range(99, -1, -1)), 1.0, 0.06),
                                        (DDIMSampler(schedule, 20).timesteps.tolist(), 0.0, 0.1)]:
        mean, std = exact_output_moments(schedule, visited, eta)
        assert abs(mean - MU) < 0.01 and abs(std / S - 1) < std_tolerance, (mean, std)


def test_ddpm_with_oracle_matches_data_distribution():
    schedule = cosine_schedule(100)
    result = DDPMSampler(schedule).sample(gaussian_oracle(schedule), SHAPE, None,
                                          generator=torch.Generator().manual_seed(4))
    assert result.x0.shape == SHAPE and result.x0.dtype == torch.float32 and result.trajectory is None
    assert_moments(result.x0, *exact_output_moments(schedule, list(range(99, -1, -1)), eta=1.0))
    assert abs(result.x0.mean().item() - MU) < 0.01 and abs(result.x0.std().item() / S - 1) < 0.06


def test_ddim20_deterministic_with_oracle_matches_data_distribution():
    schedule = cosine_schedule(100)
    sampler = DDIMSampler(schedule, steps=20, eta=0.0)
    x = sampler.sample(gaussian_oracle(schedule), SHAPE, None, generator=torch.Generator().manual_seed(5)).x0
    assert_moments(x, *exact_output_moments(schedule, sampler.timesteps.tolist(), eta=0.0))
    assert abs(x.mean().item() - MU) < 0.01 and abs(x.std().item() / S - 1) < 0.1


def test_ddim_with_few_stochastic_steps_matches_exact_propagation():
    schedule = cosine_schedule(100)
    sampler = DDIMSampler(schedule, steps=10, eta=0.5)
    x = sampler.sample(gaussian_oracle(schedule), SHAPE, None, generator=torch.Generator().manual_seed(6)).x0
    assert_moments(x, *exact_output_moments(schedule, sampler.timesteps.tolist(), eta=0.5))


def test_ddim_all_steps_eta1_is_ddpm():
    schedule = linear_schedule()
    ddim = DDIMSampler(schedule, steps=100, eta=1.0)
    assert ddim.timesteps.tolist() == list(range(99, -1, -1))
    # sigma^2 is the DDPM posterior variance beta-tilde at every step
    torch.testing.assert_close(ddim.sigmas**2, schedule.posterior_variance.flip(0), rtol=1e-5, atol=1e-12)
    oracle = gaussian_oracle(schedule)
    x_ddim = ddim.sample(oracle, SHAPE, None, generator=torch.Generator().manual_seed(7)).x0
    x_ddpm = DDPMSampler(schedule).sample(oracle, SHAPE, None, generator=torch.Generator().manual_seed(7)).x0
    # same draws in the same order: the same samples up to float32 rounding, hence the same statistics
    torch.testing.assert_close(x_ddim, x_ddpm, atol=1e-4, rtol=1e-4)
    x_other = DDPMSampler(schedule).sample(oracle, SHAPE, None, generator=torch.Generator().manual_seed(8)).x0
    assert_moments(x_ddim, x_other.mean().item(), x_other.std().item())


@pytest.mark.parametrize("sampler_kind", ["ddpm", "ddim10_eta0.5"])
def test_a_temperature_scales_every_noise_the_sampler_draws(sampler_kind):
    schedule = cosine_schedule(100)
    sampler = (DDPMSampler(schedule, temperature=0.5) if sampler_kind == "ddpm"
               else DDIMSampler(schedule, steps=10, eta=0.5, temperature=0.5))
    x = sampler.sample(gaussian_oracle(schedule), SHAPE, None, generator=torch.Generator().manual_seed(12)).x0
    expected = exact_output_moments(schedule, sampler.timesteps.tolist(), eta=1.0 if sampler_kind == "ddpm" else 0.5,
                                    temperature=0.5)
    assert_moments(x, *expected)
    # the samples keep the data's mean and come out narrower than the data
    assert abs(x.mean().item() - MU) < 0.01 and x.std().item() < 0.75 * S


def test_deterministic_ddim_at_a_temperature_shrinks_the_samples_about_the_mean_by_it():
    """DDIM at eta 0 is an affine map of x_T (the Gaussian oracle is affine in x_t), and the
    temperature scales only x_T: the same draws come out exactly that much nearer the map's image
    of x_T = 0, the output mean."""
    schedule = cosine_schedule(100)
    oracle = gaussian_oracle(schedule)
    draws = [DDIMSampler(schedule, steps=20, temperature=tau).sample(
        oracle, (4096, 3), None, generator=torch.Generator().manual_seed(13)).x0 for tau in (1.0, 0.3)]
    centre = DDIMSampler(schedule, steps=20).sample(oracle, (1, 3), None, noise=torch.zeros(1, 3)).x0
    torch.testing.assert_close(draws[1] - centre, 0.3 * (draws[0] - centre), atol=2e-5, rtol=1e-4)
    given = torch.randn(8, 3, generator=torch.Generator().manual_seed(14))  # given noise is used as given
    torch.testing.assert_close(DDIMSampler(schedule, steps=20, temperature=0.3).sample(oracle, (8, 3), None, noise=given).x0,
                               DDIMSampler(schedule, steps=20).sample(oracle, (8, 3), None, noise=given).x0)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(DiffusionError, match="temperature"):
            DDIMSampler(schedule, temperature=bad)
        with pytest.raises(DiffusionError, match="temperature"):
            DDPMSampler(schedule, temperature=bad)


@pytest.mark.parametrize("sampler_kind", ["ddpm", "ddim10_eta0.5"])
def test_a_temperature_per_entry_gives_each_entry_the_spread_of_its_own_temperature(sampler_kind):
    """A (2, 3) tensor of temperatures over samples of shape (B, 2, 3): each entry's samples have
    the exact moments of a sampler run at that entry's temperature alone, and the entries'
    draws stay independent of each other."""
    schedule = cosine_schedule(100)
    temperatures = torch.tensor([[1.0, 0.5, 0.3], [0.8, 1.0, 0.5]])
    sampler = (DDPMSampler(schedule, temperature=temperatures) if sampler_kind == "ddpm"
               else DDIMSampler(schedule, steps=10, eta=0.5, temperature=temperatures))
    x = sampler.sample(gaussian_oracle(schedule), (12000, 2, 3), None, generator=torch.Generator().manual_seed(15)).x0
    eta = 1.0 if sampler_kind == "ddpm" else 0.5
    for row in range(2):
        for column in range(3):
            tau = temperatures[row, column].item()
            assert_moments(x[:, row, column], *exact_output_moments(schedule, sampler.timesteps.tolist(), eta, tau))
    entries = x.reshape(len(x), -1)
    correlation = torch.corrcoef(entries.T) - torch.eye(6)
    assert correlation.abs().max() < 0.05  # 12k draws: each |r| has a standard error of ~0.009
    assert "per entry (2, 3) in [0.3, 1]" in repr(sampler)
    for wrong in (torch.ones(3, 2), torch.ones(12001, 2, 3)):  # neither broadcasts against (B, 2, 3) as it is
        with pytest.raises(DiffusionError, match="do not broadcast"):
            DDPMSampler(schedule, temperature=wrong).sample(gaussian_oracle(schedule), (12000, 2, 3), None)
    for bad in (torch.tensor([1.0, 0.0]), torch.tensor([[float("nan")]]), torch.tensor([])):
        with pytest.raises(DiffusionError, match="temperatures must be finite and > 0"):
            DDIMSampler(schedule, temperature=bad)


def test_ddim_eta0_is_deterministic_given_the_initial_noise():
    schedule = linear_schedule()
    sampler = DDIMSampler(schedule, steps=20, eta=0.0)
    oracle = gaussian_oracle(schedule)
    noise = torch.randn(256, 3, generator=torch.Generator().manual_seed(9))
    first = sampler.sample(oracle, noise.shape, None, generator=torch.Generator().manual_seed(10), noise=noise).x0
    second = sampler.sample(oracle, noise.shape, None, generator=torch.Generator().manual_seed(11), noise=noise).x0
    assert torch.equal(first, second)
    stochastic = DDIMSampler(schedule, steps=20, eta=1.0)
    third = stochastic.sample(oracle, noise.shape, None, generator=torch.Generator().manual_seed(10), noise=noise).x0
    fourth = stochastic.sample(oracle, noise.shape, None, generator=torch.Generator().manual_seed(11), noise=noise).x0
    assert not torch.allclose(third, fourth)


@pytest.mark.parametrize("steps", [1, 2, 7, 20, 33, 99, 100])
def test_ddim_timesteps_are_evenly_spaced(steps):
    timesteps = DDIMSampler(linear_schedule(), steps=steps).timesteps
    assert len(timesteps) == steps and timesteps.dtype == torch.long
    assert timesteps[0] == 99 and (steps == 1 or timesteps[-1] == 0)
    assert (timesteps[:-1] > timesteps[1:]).all()  # strictly descending, so distinct
    if steps > 1:
        ideal = np.linspace(99, 0, steps)
        assert np.abs(timesteps.numpy() - ideal).max() <= 0.5


def test_clip_x0_keeps_predictions_in_range():
    schedule = linear_schedule()
    oracle = gaussian_oracle(schedule, mu=3.0, s=0.1)  # data far outside the clip range
    for sampler in [DDPMSampler(schedule, clip_x0=(-1, 1)), DDIMSampler(schedule, 10, clip_x0=(-1, 1))]:
        x = sampler.sample(oracle, (512, 2), None, generator=torch.Generator().manual_seed(12)).x0
        assert x.max().item() <= 1.0 + 1e-5  # the last step returns (the mean of) a clipped x0
    with pytest.raises(DiffusionError):
        DDPMSampler(schedule, clip_x0=(1, -1))


def test_trajectory_records_every_step():
    schedule = linear_schedule()
    oracle = gaussian_oracle(schedule)
    for sampler, expected_length in [(DDPMSampler(schedule), 100), (DDIMSampler(schedule, 20), 20)]:
        result = sampler.sample(oracle, (8, 5, 3), None, generator=torch.Generator().manual_seed(13),
                                record_trajectory=True)
        assert len(result.trajectory) == expected_length
        assert all(x.shape == (8, 5, 3) and x.device.type == "cpu" and not x.requires_grad
                   for x in result.trajectory)
        assert torch.equal(result.trajectory[-1], result.x0)
        assert not torch.equal(result.trajectory[0], result.trajectory[-1])


def test_sampler_passes_t_and_condition_and_checks_the_output_shape():
    schedule = linear_schedule(10)
    seen = []

    def eps_model(x_t, t, condition):
        seen.append((t.clone(), condition))
        return torch.zeros_like(x_t)

    condition = {"points": torch.zeros(4, 16, 3)}
    DDIMSampler(schedule, steps=4).sample(eps_model, (4, 2), condition)
    assert [t.tolist() for t, _ in seen] == [[9] * 4, [6] * 4, [3] * 4, [0] * 4]
    assert all(c is condition for _, c in seen)
    with pytest.raises(ValueError, match="eps_model returned shape"):
        DDPMSampler(schedule).sample(lambda x, t, c: x[:, :1], (4, 2), None)


# ------------------------------------------------------------------------------------------------
# classifier-free guidance


class ToyConditionalModel:
    """eps_cond = x + condition (per sample), eps_uncond = 0.5 x - t; records its calls."""

    def __init__(self):
        self.calls = []

    def __call__(self, x_t, t, condition, drop_condition=False):
        self.calls.append((x_t.shape[0], drop_condition))
        if isinstance(condition, tuple):
            assert condition[1] is None and condition[0].shape[0] == x_t.shape[0]
        if isinstance(condition, dict):
            c = condition["c"]
        else:
            c = condition[0] if isinstance(condition, tuple) else condition.c
        drop = torch.as_tensor(drop_condition, device=x_t.device).expand(x_t.shape[0]).reshape(-1, 1)
        conditional = x_t + c
        unconditional = 0.5 * x_t - t.reshape(-1, 1).float()
        return torch.where(drop, unconditional, conditional)


class OpaqueCondition:
    def __init__(self, c):
        self.c = c


def test_classifier_free_guidance_combines_predictions():
    generator = torch.Generator().manual_seed(14)
    x = torch.randn(6, 3, generator=generator)
    t = torch.arange(6)
    c = torch.randn(6, 3, generator=generator)
    eps_cond, eps_uncond = x + c, 0.5 * x - t.reshape(-1, 1).float()
    two_calls = [(6, False), (6, True)]
    for condition, expected_calls in [({"c": c}, [(12, "tensor")]),  # batched: one call of batch 2B
                                      ({"c": c, "names": ["a"] * 6}, two_calls),  # strings: not guessed
                                      ((c, None), [(12, "tensor")]),  # tuples are doubled too
                                      (OpaqueCondition(c), two_calls)]:
        model = ToyConditionalModel()
        eps = ClassifierFreeGuidance(model, scale=3.0)(x, t, condition)
        torch.testing.assert_close(eps, eps_uncond + 3.0 * (eps_cond - eps_uncond))
        assert [(n, "tensor" if isinstance(d, torch.Tensor) else d) for n, d in model.calls] == expected_calls
        if expected_calls[0][1] == "tensor":
            assert model.calls[0][1].tolist() == [False] * 6 + [True] * 6

    model = ToyConditionalModel()
    torch.testing.assert_close(ClassifierFreeGuidance(model, 1.0)(x, t, {"c": c}), eps_cond)
    assert model.calls == [(6, False)]  # scale 1: the conditional model only, one call
    torch.testing.assert_close(ClassifierFreeGuidance(ToyConditionalModel(), 0.0)(x, t, {"c": c}), eps_uncond)
    model = ToyConditionalModel()
    eps = ClassifierFreeGuidance(model, 2.0, batch_calls=False)(x, t, {"c": c})
    torch.testing.assert_close(eps, eps_uncond + 2.0 * (eps_cond - eps_uncond))
    assert model.calls == [(6, False), (6, True)]


def test_classifier_free_guidance_works_inside_a_sampler():
    schedule = linear_schedule(20)
    c = torch.full((16, 2), 0.3)
    for condition in [{"c": c}, OpaqueCondition(c)]:
        guided = ClassifierFreeGuidance(ToyConditionalModel(), scale=2.5)
        x = DDIMSampler(schedule, 5).sample(guided, (16, 2), condition, generator=torch.Generator().manual_seed(15)).x0
        assert x.shape == (16, 2) and torch.isfinite(x).all()


# ------------------------------------------------------------------------------------------------
# physics guidance


def squared_distance_to(target: float):
    return lambda x: ((x - target) ** 2).flatten(1).sum(1)


def test_physics_guidance_gradient_is_clipped_and_scaled():
    guidance = PhysicsGuidance(squared_distance_to(1.0), scale=3.0, clip=0.1)
    x = torch.tensor([[1.02, 0.5, 1.0], [3.0, 1.0, -2.0]])
    t = torch.zeros(2, dtype=torch.long)
    with torch.no_grad():  # as inside the samplers
        step = guidance(x, t)
    raw = 2 * (x - 1.0)
    torch.testing.assert_close(guidance.gradient(x), raw)
    torch.testing.assert_close(step, 3.0 * raw.clamp(-0.1, 0.1))
    assert step.abs().max().item() == pytest.approx(0.3) and not step.requires_grad
    with pytest.raises(ValueError, match="per-sample losses"):
        PhysicsGuidance(lambda x: (x**2).sum())(x, t)


def test_physics_guidance_moves_samples_toward_lower_objective():
    schedule = linear_schedule()
    oracle = gaussian_oracle(schedule, mu=0.0, s=0.5)
    target = 1.0
    guidance = PhysicsGuidance(squared_distance_to(target), scale=20.0, clip=1.0)
    for sampler in [DDPMSampler(schedule), DDIMSampler(schedule, 20, eta=0.0)]:
        plain = sampler.sample(oracle, (2000, 3), None, generator=torch.Generator().manual_seed(16)).x0
        guided = sampler.sample(oracle, (2000, 3), None, generator=torch.Generator().manual_seed(16),
                                guidance=guidance).x0
        objective = squared_distance_to(target)
        assert objective(guided).mean() < 0.8 * objective(plain).mean()
        assert guided.mean().item() > plain.mean().item() + 0.1  # pulled toward the target


def test_low_noise_guidance_acts_only_where_alphas_cumprod_reaches_the_threshold():
    schedule = linear_schedule(100, 1e-4, 0.2)
    abar = _abar64(schedule)
    seen = []

    def recording_guidance(x_mean, t):
        seen.append(int(t[0]))
        return torch.ones_like(x_mean)

    sampler = DDIMSampler(schedule, 20)
    low_noise = LowNoiseGuidance(recording_guidance, schedule, 0.6)
    sampler.sample(gaussian_oracle(schedule), (4, 3), None, generator=torch.Generator().manual_seed(1), guidance=low_noise)
    visited = sampler.timesteps.tolist()[:-1]  # the last jump (to abar = 1) has no variance: never guided
    assert seen == [t for t in visited if abar[t] >= 0.6] and 0 < len(seen) < len(visited)
    zeros = low_noise(torch.ones(4, 3), torch.full((4,), visited[0]))  # a noisy step: zeros, nothing called
    assert torch.equal(zeros, torch.zeros(4, 3)) and len(seen) == len([t for t in visited if abar[t] >= 0.6])
    # threshold 0 is the wrapped guidance itself, step for step
    guidance = PhysicsGuidance(squared_distance_to(1.0), scale=20.0, clip=1.0)
    draws = [sampler.sample(gaussian_oracle(schedule), (50, 3), None, generator=torch.Generator().manual_seed(2),
                            guidance=g).x0 for g in (guidance, LowNoiseGuidance(guidance, schedule, 0.0))]
    torch.testing.assert_close(draws[0], draws[1], rtol=0, atol=0)
    with pytest.raises(DiffusionError, match="min_alpha_cumprod"):
        LowNoiseGuidance(guidance, schedule, 1.5)


def test_physics_guidance_is_applied_to_the_posterior_mean_scaled_by_its_variance():
    schedule = linear_schedule()
    oracle = gaussian_oracle(schedule)
    calls = []

    class ConstantPush:
        def __call__(self, x_mean, t):
            calls.append((x_mean.clone(), t.clone()))
            return torch.ones_like(x_mean)

    noise = torch.randn(64, 2, generator=torch.Generator().manual_seed(17))
    plain = DDPMSampler(schedule).sample(oracle, noise.shape, None, generator=torch.Generator().manual_seed(18),
                                         noise=noise, record_trajectory=True)
    pushed = DDPMSampler(schedule).sample(oracle, noise.shape, None, generator=torch.Generator().manual_seed(18),
                                          noise=noise, guidance=ConstantPush(), record_trajectory=True)
    assert len(calls) == 99 and calls[0][1].tolist() == [99] * 64 and calls[-1][1].tolist() == [1] * 64
    t = torch.full((64,), 99)
    expected_mean, variance, _ = schedule.posterior(schedule.predict_x0(noise, t, oracle(noise, t, None)), noise, t)
    torch.testing.assert_close(calls[0][0], expected_mean)
    # first step: the same noise is added to a mean moved by -variance * 1
    torch.testing.assert_close(pushed.trajectory[0], plain.trajectory[0] - schedule.posterior_variance[99])

    # guided DDIM over every step with eta = 1 is guided DDPM (the same variance scales the push)
    guidance = PhysicsGuidance(squared_distance_to(1.0), scale=20.0, clip=1.0)
    ddpm = DDPMSampler(schedule).sample(oracle, (512, 2), None, generator=torch.Generator().manual_seed(19),
                                        guidance=guidance).x0
    ddim = DDIMSampler(schedule, 100, eta=1.0).sample(oracle, (512, 2), None, guidance=guidance,
                                                       generator=torch.Generator().manual_seed(19)).x0
    torch.testing.assert_close(ddim, ddpm, atol=1e-4, rtol=1e-4)


def test_ddim_guided_per_step_is_as_strong_at_any_number_of_steps():
    schedule = linear_schedule()
    oracle = gaussian_oracle(schedule)
    default = DDIMSampler(schedule, 20)  # one push per jump, by its beta-tilde
    pushes = [jump for jump, in default.guidance_steps]
    assert [s for s, _ in pushes] == default.timesteps.tolist()
    torch.testing.assert_close(torch.tensor([v for _, v in pushes]), default.jump_variances)
    for steps in (100, 37, 20, 1):  # each jump's pushes: the steps it spans, with the schedule's own beta-tilde
        sampler = DDIMSampler(schedule, steps, guidance_per_step=True)
        pushes = [push for jump in sampler.guidance_steps for push in jump]
        assert [s for s, _ in pushes] == list(range(schedule.num_steps - 1, -1, -1))
        torch.testing.assert_close(torch.tensor([v for _, v in pushes], dtype=torch.float64),
                                   schedule.posterior_variance.flip(0).double(),
                                   rtol=1e-5, atol=1e-9)
    # each push at the mean the one before moved: a guidance is called at 20 steps where it is at
    # 100, and a constant push moves the samples as far (one push per jump: 16 % less at 20 steps)
    noise = torch.randn(256, 2, generator=torch.Generator().manual_seed(23))
    shifts, calls = {}, {}
    for steps in (100, 50, 20):
        sampler, seen = DDIMSampler(schedule, steps, guidance_per_step=True), []

        def constant_push(x_mean, t):
            seen.append((int(t[0]), x_mean.clone()))
            return torch.ones_like(x_mean)

        free = sampler.sample(oracle, noise.shape, None, noise=noise).x0
        pushed = sampler.sample(oracle, noise.shape, None, noise=noise, guidance=constant_push).x0
        shifts[steps], calls[steps] = float((free - pushed).mean()), seen
    assert [t for t, _ in calls[20]] == [t for t, _ in calls[100]] == list(range(99, 0, -1))
    second_step = DDIMSampler(schedule, 20).timesteps[1]
    first_jump = [x for t, x in calls[20] if t > second_step]  # the pushes of DDIM-20's first jump, in turn
    assert len(first_jump) > 1 and all(torch.allclose(b, a - v) for a, b, v in
                                       zip(first_jump, first_jump[1:], schedule.posterior_variance.flip(0).tolist()))
    assert shifts[100] > 0.1
    assert abs(shifts[50] / shifts[100] - 1) < 0.03 and abs(shifts[20] / shifts[100] - 1) < 0.03, shifts


# ------------------------------------------------------------------------------------------------
# training loss


def test_diffusion_loss_oracle_beats_trivial_predictors():
    schedule = cosine_schedule(100)
    generator = torch.Generator().manual_seed(20)
    x0 = MU + S * torch.randn(4096, 6, generator=generator)  # data from the oracle's distribution
    oracle = gaussian_oracle(schedule)

    def loss(model, seed):
        return diffusion_loss(model, schedule, x0, None, generator=torch.Generator().manual_seed(seed)).item()

    zero = loss(lambda x, t, c: torch.zeros_like(x), 21)
    oracle_loss = loss(oracle, 21)
    assert zero == pytest.approx(1.0, abs=0.03)  # E[noise^2] = 1
    # the oracle's expected loss is the mean posterior variance of eps, 1 - E_t[(1 - abar) / (abar S^2 + 1 - abar)]
    abar = _abar64(schedule)
    expected = np.mean(1 - (1 - abar) / (abar * S**2 + 1 - abar))
    assert oracle_loss == pytest.approx(expected, abs=0.02) and oracle_loss < 0.5 * zero
    # a biased predictor does worse than the oracle on the same draws
    assert loss(lambda x, t, c: oracle(x, t, c) + 0.3, 21) > oracle_loss + 0.05


def test_a_v_network_through_epsilon_from_v_samples_the_data_distribution():
    # on the default recipe's schedule (betas to 0.2: abar_T ~ 4e-5), where eps -> x0 divides by
    # sqrt(abar): the conversion must not lose the data there
    schedule = linear_schedule(100, 1e-4, 0.2)
    assert schedule.alphas_cumprod[-1] < 1e-4
    for sampler, eta in [(DDIMSampler(schedule, steps=20, eta=0.0), 0.0), (DDPMSampler(schedule), 1.0)]:
        x = sampler.sample(EpsilonFromV(gaussian_v_oracle(schedule), schedule), SHAPE, None,
                           generator=torch.Generator().manual_seed(7)).x0
        assert_moments(x, *exact_output_moments(schedule, sampler.timesteps.tolist(), eta=eta))
    # and the wrapped v-oracle is the eps-oracle
    x_t, t = torch.randn(64, 4, generator=torch.Generator().manual_seed(8)), torch.arange(64) % 100
    torch.testing.assert_close(EpsilonFromV(gaussian_v_oracle(schedule), schedule)(x_t, t, None),
                               gaussian_oracle(schedule)(x_t, t, None), atol=1e-5, rtol=1e-5)


def test_the_v_loss_of_the_v_oracle_is_the_posterior_variance_of_v():
    schedule = cosine_schedule(100)
    generator = torch.Generator().manual_seed(22)
    x0 = MU + S * torch.randn(4096, 6, generator=generator)

    def loss(model, prediction):
        return diffusion_loss(model, schedule, x0, None, generator=torch.Generator().manual_seed(23),
                              prediction=prediction).item()

    # Var(v | x_t) = Var(eps | x_t) / abar = S^2 / (abar S^2 + 1 - abar): S^2 at pure noise (v = -x0), 1 at none
    abar = _abar64(schedule)
    expected = np.mean(S**2 / (abar * S**2 + 1 - abar))
    v_loss = loss(gaussian_v_oracle(schedule), "v")
    assert v_loss == pytest.approx(expected, abs=0.02)
    # the eps-oracle is the wrong target for a v loss, and the v-oracle for an eps loss
    assert loss(gaussian_oracle(schedule), "v") > v_loss + 0.1
    assert loss(gaussian_v_oracle(schedule), "epsilon") > loss(gaussian_oracle(schedule), "epsilon") + 0.1
    with pytest.raises(DiffusionError, match="prediction"):
        loss(gaussian_oracle(schedule), "x0")


def test_diffusion_loss_mask_and_condition_dropout():
    schedule = linear_schedule()
    x0 = torch.zeros(64, 5, 3)  # (B, tokens, D)
    mask = torch.zeros(64, 5, dtype=torch.bool)
    mask[:, :2] = True

    def half_right(x, t, c):  # right on the first two tokens, wrong by 1 elsewhere
        eps_exact = (x - schedule.sqrt_alphas_cumprod[t].reshape(-1, 1, 1) * x0) \
            / schedule.sqrt_one_minus_alphas_cumprod[t].reshape(-1, 1, 1)
        wrong = torch.ones_like(x)
        wrong[:, :2] = 0
        return eps_exact + wrong

    full = diffusion_loss(half_right, schedule, x0, None, generator=torch.Generator().manual_seed(22))
    masked = diffusion_loss(half_right, schedule, x0, None, generator=torch.Generator().manual_seed(22), mask=mask)
    assert full.item() == pytest.approx(3 / 5, abs=1e-3) and masked.item() < 1e-6
    assert full.ndim == 0
    with pytest.raises(ValueError, match="mask shape"):
        diffusion_loss(half_right, schedule, x0, None, mask=mask[:, :3])

    seen = {}

    def records_drop(x, t, c, drop_condition=False):
        seen["drop"] = drop_condition
        return torch.zeros_like(x)

    diffusion_loss(records_drop, schedule, torch.zeros(4000, 2), None, generator=torch.Generator().manual_seed(23),
                   condition_dropout=0.25)
    drop = seen["drop"]
    assert drop.dtype == torch.bool and drop.shape == (4000,) and abs(drop.float().mean().item() - 0.25) < 0.03

    # gradients flow to the model's parameters
    weight = torch.zeros((), requires_grad=True)
    diffusion_loss(lambda x, t, c: weight * x, schedule, torch.ones(8, 2), None).backward()
    assert weight.grad is not None and weight.grad.item() != 0
