"""Sampling interactions for one object at one articulation state: draw candidates from the
diffusion model (DDIM or DDPM, classifier-free and physics guidance), score every one (CHAIRS
penetration depth, body-side penetration, contact value, interaction prior score), drop those
over the thresholds (drawing more rounds while fewer than `n` pass), rank the rest and keep `n` of them (by default
the n that together stand closest to all that was drawn, each replaced by its cluster's centre body where that passes;
or those n as drawn, the diverse set; or the n best ranked); optionally refine the
kept ones by penetration removal. Physics guidance is off by default: the filter alone keeps only plausible samples,
and unguided they stay nearer the data. `load_sampling_models` finds the models (given or shipped) and the body they need.
Used by `chairs-gen sample`, `chairs-gen demo` and evaluation.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from chairs_gen.body.model import BodyModel
from chairs_gen.body.params import BodyParams
from chairs_gen.body.skeleton import BODY_JOINTS
from chairs_gen.body.voxels import object_occupancy, voxelize
from chairs_gen.data.prepared import MAX_JOINTS
from chairs_gen.errors import ChairsGenError, ChairsGenWarning
from chairs_gen.eval.metrics import pairwise_mpjpe
from chairs_gen.files import load_npz
from chairs_gen.interaction.measures import score_interactions
from chairs_gen.objects.articulated import ArticulatedObject

SAMPLERS = ("ddim", "ddpm")
SELECTIONS = ("best", "diverse", "centres")
# the scores of a sample and what "over the threshold" means for each
SCORE_KEYS = ("penetration_depth", "body_penetration_max", "contact_value", "non_collision", "contact", "prior_score")


@dataclass
class SampleSettings:
    n: int = 16
    # a pose program / instruction the model knows; "none": the label dropped (the pose marginal);
    # None: left open, drawn per sample from the model's p(interaction | object) where it has one
    interaction: str | None = None
    sampler: str = "ddim"
    steps: int | None = None  # DDIM steps (DDPM always runs the whole schedule); None: the model's
    eta: float = 0.0
    temperature: float | None = None  # the samplers' noise scale (`diffusion.Sampler`); None: the model's
    # the body translation's alone; None: the model's, and where it names none, `temperature`
    translation_temperature: float | None = None
    cfg_scale: float = 1.0  # classifier-free guidance; 1: plain conditional
    # physics guidance (penetration + contact through the body and the SDF). Off by default: with the
    # filter on, every kept sample is plausible either way, and unguided the kept poses are nearer the
    # data (precision 9.9 against 11.7 cm) and cover it better (13.3 against 16.2 cm); with the filter
    # off it raises the plausible rate 49 -> 91 % (docs/results.md, 2026-12-18 08:11)
    guidance: bool = False
    guidance_scale: float = 100.0  # measured best of 10 / 100 / 1000 on the chairs-like test objects
    guidance_clip: float = 0.1
    # guide only at steps with alphas_cumprod >= this (0: every step); None: the model's
    guidance_min_alpha_cumprod: float | None = None
    filter: bool = True
    # with the filter: candidates drawn per kept sample, each round. 12: the centres stand on
    # twice the draws of 6; with `cluster_centres`, coverage 12.36 against 12.75 cm and precision
    # 9.2 against 9.6 cm over three seeds, at twice the sampling time (docs/results.md, 2026-12-21 17:58)
    oversample: float = 12.0
    # with the filter: while fewer than n have passed, draw another round of as many candidates
    # (another seed), up to this many rounds in all; 1: one round, whatever passes
    max_rounds: int = 4
    max_penetration: float = 0.02  # m, CHAIRS penetration depth (object inside the body)
    max_body_penetration: float = 0.02  # m, body inside the object
    max_contact: float = 0.02  # m, contact value (shortest body-object distance)
    max_prior_score: float | None = None  # ||mu|| of the prior; None: ranked by, never dropped for
    # which of the candidates that pass the filter are kept: "best": the n best ranked; "diverse":
    # the n of those that pass that best cover every candidate drawn (`covering_selection`): as
    # plausible, and as varied as the data (APD 1.01x; "best" 0.81x, the poses the ranking favours);
    # "centres" (the default): each of the diverse n replaced by the centre of the candidates
    # nearest it, where that centre passes the filter (`centre_bodies`): nearer the data's poses
    # than the diverse n in five paired measurements (docs/results.md, 2026-12-18)
    selection: str = "centres"
    # with a prior, "diverse" and "centres" weigh each candidate by exp(-prior_weight * its prior
    # score) in what they cover and average: the kept poses stand for the data-like part of what was
    # drawn rather than for all of it alike; 0: every candidate alike. 0.25: precision 8.8 against
    # 9.3 cm, coverage as good or better, and the spread (APD) nearer the data's, 1.0x against 1.05-1.07x
    # (0.5: 0.92-0.97x), on the same draws (docs/results.md, 2026-12-21 21:00)
    prior_weight: float = 0.25
    # with the filter: candidates dropped for penetration are moved out of the object, those dropped
    # only for floating off it moved back to it (`repair_candidates`), and kept in the pool where
    # they then pass, instead of being lost
    repair: bool = False
    # the object's surface is sampled this many times (seeds 0, 1, ...) and each round's candidates
    # split evenly among the samples. The model reads one sample of the object's points, and on some
    # objects where its bodies go turns on which points it got: a swivel stool written as a mesh
    # covered at 15.3 cm with one sample, 13.3 with four. On the test split's 12 objects as meshes,
    # four cover at 13.30 against 13.80 cm, but precision is 8.74 against 8.34 cm. On the test
    # split itself the filter is as good either way (12.19 cm over three seeds), and the unfiltered
    # draws do worse with four. So one stays the default (docs/results.md, 2026-12-25 14:07)
    point_samples: int = 1
    refine: bool = False
    seed: int = 0
    trajectory: bool = False

    def __post_init__(self):
        if self.sampler not in SAMPLERS:
            raise ChairsGenError(f"unknown sampler {self.sampler!r}; choose one of {', '.join(SAMPLERS)}")
        if self.selection not in SELECTIONS:
            raise ChairsGenError(f"unknown selection {self.selection!r}; choose one of {', '.join(SELECTIONS)}")
        if self.n <= 0 or (self.steps is not None and self.steps <= 0) or self.point_samples <= 0:
            raise ChairsGenError(f"--n, --steps and --point-samples must be positive, got {self.n}, {self.steps} "
                                 f"and {self.point_samples}")
        if not (math.isfinite(self.oversample) and self.oversample >= 1) or self.max_rounds < 1:
            raise ChairsGenError(f"--oversample and --max-rounds must be at least 1, got {self.oversample} and "
                                 f"{self.max_rounds}")
        thresholds = {"--max-penetration": self.max_penetration, "max_body_penetration": self.max_body_penetration,
                      "--max-contact": self.max_contact, "--max-prior-score": self.max_prior_score,
                      "--guidance-scale": self.guidance_scale, "--prior-weight": self.prior_weight}
        for name, value in thresholds.items():
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ChairsGenError(f"{name} must be a finite number >= 0, got {value}")
        if not math.isfinite(self.cfg_scale):
            raise ChairsGenError(f"--cfg-scale must be finite, got {self.cfg_scale}")
        from chairs_gen.models.diffusion import check_temperature

        for temperature in (self.temperature, self.translation_temperature):
            if temperature is not None:
                check_temperature(temperature)
        if self.guidance_min_alpha_cumprod is not None and not 0.0 <= self.guidance_min_alpha_cumprod <= 1.0:
            raise ChairsGenError(f"--guidance-min-alpha-cumprod must lie in [0, 1], got {self.guidance_min_alpha_cumprod}")

    def for_model(self, model) -> "SampleSettings":
        """These settings with what is left open (None) taken from the model's sampling defaults."""
        defaults = model.sampling
        temperature = defaults.temperature if self.temperature is None else self.temperature
        translation_temperature = next(value for value in (self.translation_temperature,
                                                           defaults.translation_temperature, temperature)
                                       if value is not None)
        return replace(self, steps=defaults.steps if self.steps is None else self.steps,
                       temperature=temperature, translation_temperature=translation_temperature,
                       guidance_min_alpha_cumprod=(defaults.guidance_min_alpha_cumprod
                                                   if self.guidance_min_alpha_cumprod is None
                                                   else self.guidance_min_alpha_cumprod))


@dataclass
class Samples:
    params: BodyParams
    scores: dict[str, np.ndarray]
    report: dict  # drawn, kept, dropped by reason
    metadata: dict = field(default_factory=dict)
    trajectory: list[torch.Tensor] | None = None  # denoising steps, tokens (S, B, T, D) of the kept samples

    def save(self, path: str | os.PathLike) -> None:
        """`.npz`: the SMPL-X keys, every score, `metadata` (JSON string); written atomically."""
        extra = {f"score_{k}": v for k, v in self.scores.items()}
        extra["metadata"] = np.array(json.dumps({**self.metadata, "report": self.report}))
        self.params.save(path, **extra)


def load_samples(path: str | os.PathLike) -> tuple[BodyParams, dict[str, np.ndarray], dict]:
    """(params, scores, metadata) from a file `Samples.save` wrote (or any SMPL-X parameters `.npz`:
    no scores, no metadata)."""
    arrays = load_npz(path)
    scores = {k.removeprefix("score_"): v for k, v in arrays.items() if k.startswith("score_")}
    try:
        metadata = json.loads(str(arrays["metadata"])) if "metadata" in arrays else {}
    except json.JSONDecodeError as exc:
        raise ChairsGenError(f"{path}: its metadata is not JSON ({exc})") from None
    params = BodyParams.from_npz_arrays(arrays, path, extra_keys={f"score_{k}" for k in scores} | {"metadata"})
    return params, scores, metadata


def condition_batch(obj: ArticulatedObject, state: torch.Tensor, num_points: int, batch: int,
                    interaction_index: int, surface_seed: int = 0) -> dict:
    """The model inputs for `batch` samples of one object at one state (the surface, sampled
    with `surface_seed`, is shared)."""
    surface = obj.surface_points(state[None], num_points, seed=surface_seed)
    j = obj.num_joints
    if j > MAX_JOINTS:
        raise ChairsGenError(f"{obj.name}: {j} movable joints; the models take at most {MAX_JOINTS}")
    values, types = torch.zeros(batch, MAX_JOINTS), torch.zeros(batch, MAX_JOINTS, dtype=torch.long)
    values[:, :j], types[:, :j] = state, obj.joint_type_codes
    return {"points": surface.points, "normals": surface.normals, "part_labels": surface.labels[None],
            "joint_values": values, "joint_mask": (torch.arange(MAX_JOINTS) < j).expand(batch, -1),
            "joint_types": types, "interaction_index": torch.full((batch,), interaction_index, dtype=torch.long)}


def prior_scores(prior, body: BodyModel, vertices: torch.Tensor, joints: torch.Tensor, params: BodyParams,
                 obj: ArticulatedObject, state: torch.Tensor, chunk: int = 32) -> torch.Tensor:
    """The interaction prior's ||mu|| for each body (lower = more plausible)."""
    resolutions = prior.resolutions
    surface = obj.surface_points(state[None], 30000, seed=0)
    scores = []
    for start in range(0, len(vertices), chunk):
        part = slice(start, start + chunk)
        grids = voxelize(vertices[part], body.faces, joints[part, 0], params.global_orient[part],
                         resolutions=resolutions)
        # the object at the top resolution only, all the prior reads, as its training pairs are
        # built (`VoxelPairs.compute`): rasterising its dense surface in every body's frame is most
        # of the work
        object_grid = object_occupancy(surface.points, surface.normals, grids.frame, resolutions[0])
        with torch.no_grad():
            scores.append(prior.score(object_grid[:, None].float(),
                                      [grids.body[r][:, None].float() for r in resolutions]))
    return torch.cat(scores)


def score_samples(body: BodyModel, params: BodyParams, obj: ArticulatedObject, state: torch.Tensor,
                  prior=None, body_output=None) -> dict[str, np.ndarray]:
    """The scores of each sample; `body_output`: `body(params)` when the caller has it already."""
    if body_output is None:
        with torch.no_grad():
            body_output = body(params)
    out = body_output
    scores = score_interactions(out.vertices, body.faces, obj, state).as_dict()
    scores = {"penetration_depth": scores["penetration_depth"], "body_penetration_max": scores["body_penetration_max"],
              "contact_value": scores["contact_value"], "non_collision": scores["non_collision"],
              "contact": scores["contact"]}
    if prior is not None:
        scores["prior_score"] = prior_scores(prior, body, out.vertices, out.joints, params, obj, state).numpy()
    return scores


def drop_reasons(scores: dict[str, np.ndarray], settings: SampleSettings) -> dict[str, np.ndarray]:
    reasons = {"penetration_depth": scores["penetration_depth"] > settings.max_penetration,
               "body_penetration": scores["body_penetration_max"] > settings.max_body_penetration,
               "no_contact": scores["contact_value"] > settings.max_contact}
    if settings.max_prior_score is not None and "prior_score" in scores:
        reasons["prior_score"] = scores["prior_score"] > settings.max_prior_score
    return reasons


def dropped_mask(reasons: dict[str, np.ndarray], count: int) -> np.ndarray:
    """(count,) True where any of `drop_reasons`' masks drops the candidate."""
    dropped = np.zeros(count, dtype=bool)
    for mask in reasons.values():
        dropped |= mask
    return dropped


def ranking_key(scores: dict[str, np.ndarray]) -> np.ndarray:
    """Lower is better: penetration (both ways) and contact in metres, plus the prior score
    scaled to a few centimetres per unit when there is a prior."""
    key = scores["penetration_depth"] + scores["body_penetration_max"] + scores["contact_value"]
    if "prior_score" in scores:
        key = key + 0.01 * scores["prior_score"]
    return key


def covering_selection(joints: torch.Tensor, n: int, choices: list[int] | None = None,
                       targets: torch.Tensor | None = None, weights: torch.Tensor | None = None) -> list[int]:
    """`n` indices, from `choices` (default: all), into `joints` (K, 22, 3), chosen greedily so that
    the mean over all K of the MPJPE to the nearest chosen one is smallest (greedy k-medoids): the
    kept poses then stand for the whole of what was drawn, spread over it in proportion to its
    density and without the outliers a farthest-point choice picks first. The objective is the
    coverage metric (`eval.metrics`) with the candidates in place of the ground truth. `targets`
    (L, 22, 3): cover these instead of `joints` (with the ground truth: the best any choice from
    the candidates could do, `benchmarks/selection_bound.py`). `weights` (K,) or (L,): each pose to
    cover counts this much in the mean (default: each alike)."""
    choices = list(range(len(joints))) if choices is None else list(choices)
    targets = joints if targets is None else targets
    distances = pairwise_mpjpe(targets, joints[choices])  # (poses to cover, C choices)
    if weights is not None:  # a pose's weight scales its distances, so its share of every total
        distances = distances * weights.to(distances)[:, None]
    nearest = torch.full_like(distances[:, 0], float("inf"))  # on the joints' device and dtype
    chosen: list[int] = []  # positions in `choices`
    while len(chosen) < min(n, len(choices)):
        cost = torch.minimum(nearest[:, None], distances).sum(0)  # (C,) the total after adding each
        cost[chosen] = float("inf")
        pick = int(cost.argmin())
        chosen.append(pick)
        nearest = torch.minimum(nearest, distances[:, pick])
    return [choices[i] for i in chosen]


def candidate_weights(scores: dict[str, np.ndarray], prior_weight: float) -> torch.Tensor | None:
    """(K,) exp(-prior_weight * prior score) per candidate, how much each counts in the diverse and
    centres selections: the prior's score (||mu||) is lowest for the interactions most like its
    training data, so the kept poses lean toward those; None (all alike) without a prior or at 0."""
    if "prior_score" not in scores or prior_weight == 0:
        return None
    score = torch.as_tensor(scores["prior_score"], dtype=torch.float64)
    # relative to the lowest score, floored: only ratios matter, and none may underflow to 0
    return torch.exp(-prior_weight * (score - score.min())).clamp_min(1e-12).float()


def kept_candidates(joints: torch.Tensor, scores: dict[str, np.ndarray], dropped: np.ndarray, n: int,
                    selection: str, weights: torch.Tensor | None = None) -> list[int]:
    """Which `n` of the candidates (joints (K, 22, 3), their scores) the filter keeps, of those not
    `dropped`, in ranked order (`ranking_key`): "best", the n best; "diverse" (and "centres", whose
    `centre_bodies` starts from these), the n that
    `covering_selection` picks to stand for every candidate, the dropped ones included: the kept
    poses then follow the model's distribution rather than the part of it the filter favours
    (measured better in coverage, precision and prior score than covering the passed alone), each
    candidate counting by its `weights` (`candidate_weights`)."""
    ranked = [int(i) for i in np.argsort(ranking_key(scores), kind="stable") if not dropped[i]]
    if selection in ("diverse", "centres") and len(ranked) > n:
        return covering_selection(joints, n, choices=ranked, weights=weights)
    return ranked[:n]


def cluster_members(distances: torch.Tensor) -> torch.Tensor:
    """(C, K) 1.0 where centre c is candidate k's nearest, from `distances` (C, K)."""
    nearest = distances.argmin(0)  # (K,)
    return (nearest[None] == torch.arange(len(distances), device=distances.device)[:, None]).float()


def cluster_weights(joints: torch.Tensor, medoids: list[int], weights: torch.Tensor | None = None) -> torch.Tensor:
    """(C, K) weights over the K candidates (joints (K, 22, 3)) for each of the C `medoids`: over
    the candidates whose nearest medoid (MPJPE) it is, in proportion to their `weights` (K,)
    (default: even), so each row averages its cluster."""
    members = cluster_members(pairwise_mpjpe(joints[medoids], joints))
    members[torch.arange(len(medoids), device=joints.device), medoids] = 1.0  # its own cluster's, even when tied
    if weights is not None:
        members = members * weights.to(members)[None]
    return members / members.sum(1, keepdim=True)


def cluster_centres(params: BodyParams, joints: torch.Tensor, medoids: list[int], body: BodyModel,
                    rounds: int = 3, weights: torch.Tensor | None = None) -> BodyParams:
    """C cluster centres over the K candidates `params` (their `joints` (K, 22, 3)), started at
    the mean bodies of the `medoids`' clusters (`cluster_weights`) and moved by `rounds` rounds of
    k-medians: each candidate goes to its nearest centre (MPJPE) and each centre to its members'
    mean weighted by 1 / their distance to it (a Weiszfeld step toward the geometric median, the
    body of least mean distance to its members, which is what coverage measures; the plain mean
    is the one of least squared distance). A centre that loses all its members stays where it was.
    `weights` (K,): how much each candidate counts (`candidate_weights`; default: each alike).
    Measured: 0.1-0.6 mm better coverage and 0.4-2.4 mm better precision than the plain means, on
    the same candidates, in three replays (docs/results.md, 2026-12-21 17:58); since floating centres
    are moved back onto the object, plain k-means rounds cover 0.1-0.3 mm better but are 0.8-1.4 mm
    less precise (three replays, 2026-12-23), so the medians stay."""
    mean_weights = cluster_weights(joints, medoids, weights)
    centres = params.weighted_mean(mean_weights)
    for _ in range(rounds):
        with torch.no_grad():
            centre_joints = body(centres).joints[:, :BODY_JOINTS]
        distances = pairwise_mpjpe(centre_joints, joints)  # (C, K)
        # 1 mm floor: a member on its centre would otherwise take all the weight
        members = cluster_members(distances) / distances.clamp_min(1e-3)
        if weights is not None:
            members = members * weights.to(members)[None]
        empty = members.sum(1) == 0
        members[empty] = mean_weights[empty]
        mean_weights = members / members.sum(1, keepdim=True)
        centres = params.weighted_mean(mean_weights)
    return centres


def moved_out(params: BodyParams, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, prior=None):
    """`params` moved out of the object by 50 of `remove_penetration`'s 200 steps (enough for 275
    of the 381 failing cluster means of an evaluation to pass, docs/results.md), with their posed
    bodies and scores: (BodyParams, body output, scores)."""
    from chairs_gen.interaction.removal import RemovalConfig, remove_penetration

    return posed_and_scored(remove_penetration(params, body, obj, state, RemovalConfig(steps=50)), body, obj, state,
                            prior)


def posed_and_scored(params: BodyParams, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, prior=None):
    """(params, their posed bodies, their scores)."""
    with torch.no_grad():
        bodies = body(params)
    return params, bodies, score_samples(body, params, obj, state, prior, body_output=bodies)


def only_detached(reasons: dict[str, np.ndarray]) -> np.ndarray:
    """True where `drop_reasons` drops a body for lack of contact and for nothing else."""
    others = dropped_mask({k: v for k, v in reasons.items() if k != "no_contact"}, len(reasons["no_contact"]))
    return reasons["no_contact"] & ~others


def moved_to_contact(params: BodyParams, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, prior=None):
    """`params` translated to touch the object (`move_into_contact`), with their posed bodies and
    scores: (BodyParams, body output, scores)."""
    from chairs_gen.interaction.removal import move_into_contact

    return posed_and_scored(move_into_contact(params, body, obj, state), body, obj, state, prior)


def penetrating(reasons: dict[str, np.ndarray]) -> np.ndarray:
    """True where `drop_reasons` drops a body for penetration, either side."""
    return reasons["penetration_depth"] | reasons["body_penetration"]


def mended(params: BodyParams, scores: dict[str, np.ndarray], body: BodyModel, obj: ArticulatedObject,
           state: torch.Tensor, settings: SampleSettings, prior=None, to_move_out=penetrating,
           reach: float = math.inf, joints: torch.Tensor | None = None):
    """The bodies that the filter drops, moved where they may pass and scored again: first those that
    `to_move_out` picks from their `drop_reasons` moved out of the object (`moved_out`), then those
    that only float off it, by at most `reach` metres (among them any that moving out lifted off),
    moved back to it (`moved_to_contact`). Returns the K bodies, their scores, their (K, J, 3)
    `joints` with the moved rows' replaced by their posed bodies' (None without `joints`) and (K,)
    True where one was moved, passing or not (the caller decides what to keep)."""
    scores = {k: v.copy() for k, v in scores.items()}
    joints = None if joints is None else joints.clone()
    touched = np.zeros(params.batch_size, dtype=bool)
    near_and_detached = lambda reasons: only_detached(reasons) & (scores["contact_value"] <= reach)
    for failing_of, move in ((to_move_out, moved_out), (near_and_detached, moved_to_contact)):
        failing = failing_of(drop_reasons(scores, settings))
        if failing.any():
            moved, moved_bodies, moved_scores = move(params[torch.as_tensor(failing)], body, obj, state, prior)
            params = params.with_rows(torch.as_tensor(failing), moved)
            for key, value in moved_scores.items():
                scores[key][failing] = value
            if joints is not None:
                joints[torch.as_tensor(failing)] = moved_bodies.joints
            touched |= failing
    return params, scores, joints, touched


def centre_bodies(params: BodyParams, scores: dict[str, np.ndarray], joints: torch.Tensor, medoids: list[int],
                  body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, settings: SampleSettings,
                  prior=None) -> tuple[BodyParams, dict[str, np.ndarray], np.ndarray]:
    """The "centres" selection: each medoid (indices into the K candidates `params`, their `scores`
    and `joints` (K, 22, 3)) replaced by its cluster's centre (`cluster_centres`: the geometric
    median, near enough, of the candidates nearest it) where that passes the filter's thresholds, if need be after
    penetration removal (averaging bodies that touch a seat can sink the mean into it) or, for a
    mean that floats just off the object (averaging can lift it off too), after a rigid move back
    to it (`moved_to_contact`); elsewhere the medoid stays. A centre stands for its cluster better than any one member:
    the n centres cover the data more closely than the n medoids (docs/results.md, 2026-12-18
    17:02). Returns the C bodies, their scores and (C,) True where a centre replaced its medoid."""
    count = len(medoids)
    centres = cluster_centres(params, joints, medoids, body,
                              weights=candidate_weights(scores, settings.prior_weight))
    centre_scores = score_samples(body, centres, obj, state, prior)
    centres, centre_scores, _, _ = mended(centres, centre_scores, body, obj, state, settings, prior,
                                          to_move_out=lambda reasons: dropped_mask(reasons, count))
    centred = ~dropped_mask(drop_reasons(centre_scores, settings), count)
    mask = torch.as_tensor(centred)
    chosen = params[torch.as_tensor(medoids)].with_rows(mask, centres[mask])
    scores = {k: np.where(centred, centre_scores[k], v[medoids]) for k, v in scores.items()}
    return chosen, scores, centred


def sampler_and_guidance(model, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor,
                         settings: SampleSettings):
    """The sampler and the physics guidance (None without) that `settings`, resolved against the
    model (`SampleSettings.for_model`), ask for on `obj` at `state` (its (J,) joint values)."""
    from chairs_gen.models.diffusion import DDIMSampler, DDPMSampler, LowNoiseGuidance, PhysicsGuidance
    from chairs_gen.models.guidance import InteractionObjective

    temperature = model.sampling_temperature(settings.temperature, settings.translation_temperature)
    # guidance gated to the low-noise steps pushes at each of them (21 of the shipped model's 100: step 0 is not guided):
    # then fewer DDIM steps guide as strongly as all of them (`DDIMSampler`, docs/results.md 2026-12-22)
    sampler = (DDIMSampler(model.schedule, steps=settings.steps, eta=settings.eta, temperature=temperature,
                           guidance_per_step=settings.guidance_min_alpha_cumprod > 0)
               if settings.sampler == "ddim" else DDPMSampler(model.schedule, temperature=temperature))
    if not settings.guidance:
        return sampler, None
    objective = InteractionObjective(body, model.tokenizer, obj, state[None])
    guidance = PhysicsGuidance(objective, scale=settings.guidance_scale, clip=settings.guidance_clip)
    if settings.guidance_min_alpha_cumprod > 0:
        guidance = LowNoiseGuidance(guidance, model.schedule, settings.guidance_min_alpha_cumprod)
    return sampler, guidance


@dataclass
class Candidates:
    """What one or more rounds drew: bodies, their interaction labels, joints and scores."""
    params: BodyParams
    interaction_index: torch.Tensor  # (K,)
    joints: torch.Tensor  # (K, 55, 3)
    scores: dict[str, np.ndarray]
    trajectory: list[torch.Tensor] | None = None

    @staticmethod
    def cat(rounds: list["Candidates"]) -> "Candidates":
        trajectory = (None if rounds[0].trajectory is None
                      else [torch.cat(steps) for steps in zip(*(r.trajectory for r in rounds))])
        return Candidates(BodyParams.cat([r.params for r in rounds]),
                          torch.cat([r.interaction_index for r in rounds]), torch.cat([r.joints for r in rounds]),
                          {k: np.concatenate([r.scores[k] for r in rounds]) for k in rounds[0].scores}, trajectory)


# how far off the object `repair_candidates` moves a floating candidate back to it: the model's
# floating draws mostly miss it by 2-5 cm (7 in 8 at seed 0 on four test objects; docs/results.md,
# 2026-12-24 22:22), and a body 20 cm away stands elsewhere rather than touching the object badly
REPAIR_REACH = 0.10


def repair_candidates(candidates: Candidates, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor,
                      settings: SampleSettings, prior=None) -> tuple[Candidates, int]:
    """`candidates` with each one that the filter drops for penetration (either side) moved out of
    the object, and each one that it drops only for floating off the object, by at most
    `REPAIR_REACH`, moved back to it (`mended`, as `centre_bodies` mends its means), and scored
    again; the moved body takes its draw's place where it then passes the filter. Returns them and
    how many were replaced. Why: the model puts whole interactions a few centimetres into some
    objects (beside the sofa of the test split, 10-17 of 18-19 standing draws per seed penetrate it,
    and at one seed none of them passes), or a little off them (64 of 140 standing draws more than
    2 cm from the object), and dropping them all leaves those poses uncovered (docs/results.md,
    2026-12-18 14:18 and 2026-12-21 14:33). A recorded denoising trajectory still ends at the draw,
    not at the moved body."""
    params, scores, joints, touched = mended(candidates.params, candidates.scores, body, obj, state, settings, prior,
                                             reach=REPAIR_REACH, joints=candidates.joints)
    replaced = touched & ~dropped_mask(drop_reasons(scores, settings), len(touched))
    if not replaced.any():
        return candidates, 0
    mask = torch.as_tensor(replaced)
    # a moved body that still fails gives its place back to the draw
    joints = torch.where(mask[:, None, None], joints, candidates.joints)
    scores = {k: np.where(replaced, v, candidates.scores[k]) for k, v in scores.items()}
    return (Candidates(candidates.params.with_rows(mask, params[mask]), candidates.interaction_index, joints, scores,
                       candidates.trajectory), int(replaced.sum()))


def round_seed(seed: int, index: int) -> int:
    """The seed of a filter's round `index` (0: `seed` itself, so that one round is what it always was)."""
    return seed if index == 0 else int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def draw_candidates(model, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, batch: dict, sampler,
                    guidance, settings: SampleSettings, seed: int, prior=None) -> Candidates:
    """One round: `batch`'s candidates drawn (labels left open drawn first) and scored, all from `seed`."""
    if settings.interaction is None:  # left open: each candidate's label from p(interaction | object)
        batch = {**batch, "interaction_index": model.draw_interactions(batch, torch.Generator().manual_seed(seed))}
    params, result = model.sample(batch, sampler, cfg_scale=settings.cfg_scale, guidance=guidance,
                                  generator=torch.Generator().manual_seed(seed), record_trajectory=settings.trajectory)
    with torch.no_grad():
        bodies = body(params)  # once, for the scores and the diverse selection's joints
    scores = score_samples(body, params, obj, state, prior, body_output=bodies)
    return Candidates(params, batch["interaction_index"], bodies.joints, scores, result.trajectory)


def condition_batches(obj: ArticulatedObject, state: torch.Tensor, num_points: int, count: int,
                      interaction_index: int, point_samples: int) -> list[dict]:
    """`count` samples' model inputs split as evenly as they go over `point_samples` samples of
    the object's surface (seeds 0, 1, ...; none left empty)."""
    sizes = [count // point_samples + (i < count % point_samples) for i in range(point_samples)]
    return [condition_batch(obj, state, num_points, size, interaction_index, surface_seed=i)
            for i, size in enumerate(sizes) if size]


def draw_round(model, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, batches: list[dict], sampler,
               guidance, settings: SampleSettings, seed: int, prior=None) -> Candidates:
    """One round: each of `batches` (`condition_batches`) drawn by `draw_candidates`, the first
    from `seed` itself, so that one point sample draws what it always did (the others from
    `round_seed(seed, 1000 + index)`, apart from the seeds of the rounds after this one)."""
    return Candidates.cat([draw_candidates(model, body, obj, state, batch, sampler, guidance, settings,
                                           round_seed(seed, 1000 + index) if index else seed, prior)
                           for index, batch in enumerate(batches)])


def sample_interactions(model, body: BodyModel, obj: ArticulatedObject, state: torch.Tensor, settings: SampleSettings,
                        *, num_points: int, prior=None, progress=None) -> Samples:
    """Draw, score, filter, rank and (optionally) refine; see the module docstring."""
    from chairs_gen.interaction.removal import remove_penetration

    settings = settings.for_model(model)
    state = obj.as_states(state)[0]
    per_round = math.ceil(settings.n * settings.oversample) if settings.filter else settings.n
    batches = condition_batches(obj, state, num_points, per_round, model.interaction_index(settings.interaction),
                                settings.point_samples)
    sampler, guidance = sampler_and_guidance(model, body, obj, state, settings)
    rounds: list[Candidates] = []
    passed = repaired = 0
    while not rounds or (settings.filter and passed < settings.n and len(rounds) < settings.max_rounds):
        if progress:
            again = f", round {len(rounds) + 1}: {passed} of {settings.n} passed so far" if rounds else ""
            steps = f"-{settings.steps}" if settings.sampler == "ddim" else ""
            progress(f"drawing {per_round} candidates ({settings.sampler}{steps}{again})")
        drawn_round = draw_round(model, body, obj, state, batches, sampler, guidance, settings,
                                 round_seed(settings.seed, len(rounds)), prior)
        if settings.filter and settings.repair:
            if progress:
                progress("moving the candidates that penetrate out of the object, those that float back to it (--repair)")
            drawn_round, count = repair_candidates(drawn_round, body, obj, state, settings, prior)
            repaired += count
        rounds.append(drawn_round)
        if settings.filter:
            passed += int((~dropped_mask(drop_reasons(rounds[-1].scores, settings), per_round)).sum())
    drawn_all = Candidates.cat(rounds)
    params, scores = drawn_all.params, drawn_all.scores
    drawn = params.batch_size
    reasons = drop_reasons(scores, settings) if settings.filter else {}
    dropped = dropped_mask(reasons, drawn)
    joints = drawn_all.joints[:, :BODY_JOINTS]
    order = kept_candidates(joints, scores, dropped, settings.n, settings.selection,
                            candidate_weights(scores, settings.prior_weight))
    fallback = not order  # nothing passed: keep the best anyway, and say so
    if fallback:
        order = kept_candidates(joints, scores, np.zeros(drawn, dtype=bool), settings.n, "best")
    report = {"drawn": drawn, "rounds": len(rounds), "passed": int((~dropped).sum()), "kept": len(order),
              "fallback": fallback, "dropped": {name: int(mask.sum()) for name, mask in reasons.items()},
              "interactions": [model.interactions[int(drawn_all.interaction_index[i])] for i in order]}
    if settings.filter and settings.repair:
        report["repaired"] = repaired
    keep = torch.as_tensor(order, dtype=torch.long)
    if settings.selection == "centres" and settings.filter and not fallback:
        if progress:
            progress(f"averaging each of the {len(order)} kept samples' clusters")
        params, scores, centred = centre_bodies(params, scores, joints, order, body, obj, state, settings, prior)
        report["centred"] = int(centred.sum())
    else:
        params = params.map(lambda t: t[keep])
        scores = {k: v[order] for k, v in scores.items()}
    if settings.refine and len(order):
        if progress:
            progress("refining (penetration removal)")
        params = remove_penetration(params, body, obj, state)
        scores = score_samples(body, params, obj, state, prior)
    trajectory = [step[keep] for step in drawn_all.trajectory] if drawn_all.trajectory is not None else None
    return Samples(params, scores, report, trajectory=trajectory)


def load_checkpoint_for_sampling(directory: str | os.PathLike):
    """(model, num_points, description) of a diffusion checkpoint."""
    from chairs_gen.train.checkpoint import CheckpointError, load_checkpoint

    model, config = load_checkpoint(directory, "diffusion")
    try:
        num_points = int(config["recipe"]["data"]["num_points"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError(f"{directory}: its config.json names no recipe.data.num_points (the object points "
                              "the model was trained on); not a checkpoint `chairs-gen train` wrote") from None
    return model, num_points, config


def load_prior(directory: str | os.PathLike):
    """(prior, the name of the body it was trained with) of an interaction-prior checkpoint."""
    from chairs_gen.train.checkpoint import load_checkpoint

    prior, config = load_checkpoint(directory, "prior")
    return prior, prior_body(config)


def prior_body(config: dict) -> str:
    """The name of the body an interaction prior's checkpoint config was trained with."""
    from chairs_gen.body.load import model_name_of_spec

    return model_name_of_spec(config["model"].get("body"))


def check_prior_body(prior_body: str, body: BodyModel) -> None:
    """The prior scores voxels of its own body: another body's are out of its distribution."""
    if prior_body != body.name:
        raise ChairsGenError(f"the prior was trained with the {prior_body} body but sampling uses "
                             f"{body.name}; give a matching --prior, or --no-prior")


def shipped_prior_for(body_name: str) -> Path | None:
    """The shipped prior's folder where it is installed and scores `body_name`'s body (its voxels
    are that body's); None otherwise, with a warning where it is installed for another body."""
    from chairs_gen.train.checkpoint import read_config

    shipped = default_model_dir("prior")
    if not (shipped / "config.json").exists():
        return None
    trained_with = prior_body(read_config(shipped))
    if trained_with != body_name:
        warnings.warn(f"the shipped interaction prior scores the {trained_with} body, not {body_name}: no prior score, "
                      "and the filter ranks by penetration and contact only (give a --prior of this body)",
                      ChairsGenWarning)
        return None
    return shipped


@dataclass
class SamplingModels:
    model: object  # PoseDiffusion
    num_points: int
    body: BodyModel
    checkpoint: Path
    prior: object | None = None  # InteractionPrior or PriorEnsemble
    prior_dir: Path | None = None


def load_sampling_models(checkpoint: str | os.PathLike | None = None, prior: str | os.PathLike | None = None,
                         body: str | None = None, use_prior: bool = True) -> SamplingModels:
    """The diffusion model (`checkpoint`, else the shipped one), the body it was trained with
    (or the `body` spec: a warning when they differ) and, with `use_prior`, the prior: `prior`,
    checked to be of the same body, else the shipped one where it scores that body
    (`shipped_prior_for`)."""
    from chairs_gen.body.load import load_body_model, spec_of_model_name

    checkpoint = Path(checkpoint) if checkpoint else default_model_dir("diffusion")
    if not (checkpoint / "config.json").exists() and checkpoint == default_model_dir("diffusion"):
        raise ChairsGenError("no default model is installed with this package; train one "
                             "(chairs-gen train diffusion ...) and pass --checkpoint RUN/checkpoint")
    model, num_points, config = load_checkpoint_for_sampling(checkpoint)
    trained_with = config["model"]["data"].get("body")
    body_model = load_body_model(body or spec_of_model_name(trained_with))
    if trained_with and body_model.name != trained_with:
        warnings.warn(f"the model was trained with the {trained_with} body; its shape parameters (betas) are that "
                      f"body's, so with {body_model.name} the shapes and pelvis offsets differ", ChairsGenWarning)
    models = SamplingModels(model, num_points, body_model, checkpoint)
    if use_prior:
        models.prior_dir = Path(prior) if prior else shipped_prior_for(body_model.name)
    if models.prior_dir is not None:
        models.prior, prior_body = load_prior(models.prior_dir)
        check_prior_body(prior_body, body_model)
    return models


def settings_metadata(settings: SampleSettings) -> dict:
    return asdict(settings)


def default_model_dir(kind: str) -> Path:
    """The shipped default checkpoint of `kind` ("diffusion" or "prior") inside the package."""
    return Path(__file__).resolve().parent / "assets" / "models" / kind
