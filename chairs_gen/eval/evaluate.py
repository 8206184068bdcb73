"""`evaluate`: sample a diffusion checkpoint on the objects of a prepared split and measure it
(`metrics.py`), per object and overall, in each variant (with and without physics guidance and
the plausibility filter). `compare`: the same for several runs on the same objects, seeds and
sample counts, written as a report (markdown table, PNG plots, one rerun recording)."""

from __future__ import annotations

import dataclasses
import json
import os
import zlib
from pathlib import Path

import numpy as np
import torch

from chairs_gen.data.prepared import PreparedDataset
from chairs_gen.errors import ChairsGenError
from chairs_gen.eval.metrics import summarise, weighted_mean

VARIANTS = {
    "plain": {"guidance": False, "filter": False},
    "guided": {"guidance": True, "filter": False},
    "filtered": {"guidance": False, "filter": True},
    "guided+filtered": {"guidance": True, "filter": True},
}
# metric -> True when higher is better (for marking the best run)
HIGHER_IS_BETTER = {"penetration_depth_mm": False, "body_penetration_mm": False, "contact_value_mm": False,
                    "non_collision": True, "contact_score": True, "plausible_rate": True, "apd_m": True,
                    "coverage_m": False, "precision_m": False, "prior_score": False}


def ground_truth_by_object(dataset: PreparedDataset, body) -> dict[str, dict]:
    """Per object: its rows' bodies (joints) and states."""
    params = dataset.body_params()
    out = {}
    for object_id, indices in dataset.indices_by_object().items():
        rows = torch.tensor(indices)
        with torch.no_grad():
            joints = body(params.map(lambda t: t[rows])).joints
        states = torch.stack([dataset.joint_values(i) for i in indices])
        out[object_id] = {"joints": joints, "states": states}
    return out


def distinct_states(states: torch.Tensor, picks: np.ndarray) -> list[int]:
    """Positions in `picks` (rows of `states`) whose state differs from every earlier pick's. The
    samples of one state are drawn in one call, so that the filter chooses them together: a rigid
    object's picks are all one (empty) state, and drawing them as separate calls would select
    each part on its own, covering the same poses several times over."""
    kept: list[int] = []
    for position, pick in enumerate(picks):
        if not any(torch.equal(states[pick], states[picks[k]]) for k in kept):
            kept.append(position)
    return kept


def object_draws(object_id: str, states: torch.Tensor, n: int, seed: int,
                 states_per_object: int = 4) -> list[tuple[int, int, int]]:
    """How the evaluation samples one object: (row of `states`, sample count, sampling seed) per
    draw, `n` samples over `states_per_object` of its ground-truth states (each distinct state
    drawn once, `distinct_states`). The states and seeds depend on the object's name, so that two
    objects get independent draws, the same for every run and variant (comparisons stay paired)."""
    rng = np.random.default_rng([seed, zlib.crc32(object_id.encode())])
    picks = rng.permutation(len(states))[:states_per_object]
    sample_seeds = rng.integers(2**31, size=len(picks))
    distinct = distinct_states(states, picks)
    picks, sample_seeds = picks[distinct], sample_seeds[distinct]
    counts = np.full(len(picks), n // len(picks))
    counts[: n - counts.sum()] += 1
    return [(int(p), int(c), int(s)) for p, c, s in zip(picks, counts, sample_seeds) if c > 0]


def evaluate(checkpoint: str | os.PathLike, data: str | os.PathLike, *, split: str = "test", n: int = 32,
             variants=tuple(VARIANTS), prior: str | os.PathLike | None = None, states_per_object: int = 4, seed: int = 0,
             objects: list[str] | None = None, progress=None, keep_samples: bool = False,
             filter_options: dict | None = None, sampling_options: dict | None = None) -> dict:
    """`sampling_options`: SampleSettings fields for every variant (e.g. `temperature`);
    `filter_options`: for the filtered variants (e.g. `selection`, `oversample`); the rest keep
    their defaults (the model's own where it names them)."""
    from chairs_gen.body.load import load_body_model, spec_of_model_name
    from chairs_gen.sampling import (SampleSettings, check_prior_body, load_checkpoint_for_sampling, load_prior,
                                     sample_interactions)

    filter_options, sampling_options = dict(filter_options or {}), dict(sampling_options or {})
    if {"guidance", "filter"} & (set(filter_options) | set(sampling_options)):
        raise ChairsGenError("guidance and filter are what the variants set; choose them with `variants`")

    if not variants:
        raise ChairsGenError(f"no variant to evaluate; choose one or more of {', '.join(VARIANTS)}")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ChairsGenError(f"unknown variant(s) {', '.join(unknown)}; choose from {', '.join(VARIANTS)}")
    model, num_points, config = load_checkpoint_for_sampling(checkpoint)
    body_spec = spec_of_model_name(config["model"]["data"].get("body"))
    body = load_body_model(body_spec)
    prior_model = None
    if prior is not None:  # a prior checkpoint folder, for the filtered variants' prior score
        prior_model, prior_body = load_prior(prior)
        check_prior_body(prior_body, body)
    dataset = PreparedDataset(data, split, num_points=num_points)
    if len(dataset) == 0:
        raise ChairsGenError(f"{data}: the {split!r} split is empty")
    truth = ground_truth_by_object(dataset, body)
    chosen = sorted(truth) if objects is None else [o for o in objects if o in truth]
    result = {"checkpoint": str(checkpoint), "data": str(data), "split": split, "n": n, "seed": seed, "body": body_spec,
              "prior": None if prior is None else str(prior),
              "sampling": dataclasses.asdict(model.sampling),  # the model's own steps and guidance onset
              "sampled_at": _sampled_at(model, sampling_options),
              # the interaction is left open: drawn per sample from the model's head, or dropped without one
              "interaction_head": model.interaction_head is not None,
              "filter_options": filter_options, "sampling_options": sampling_options,
              "objects": chosen, "articulated_objects": [o for o in chosen if dataset.object(o).num_joints],
              "variants": {}}
    samples_kept = {}
    for variant in variants:
        rows, all_scores, fallbacks = {}, {}, {}
        for object_id in chosen:
            obj = dataset.object(object_id)
            gt = truth[object_id]
            scores, joints, params = [], [], []
            for pick, count, sample_seed in object_draws(object_id, gt["states"], n, seed, states_per_object):
                options = {**VARIANTS[variant], **sampling_options}
                if options["filter"]:
                    options.update(filter_options)
                settings = SampleSettings(n=count, seed=sample_seed, **options)
                if progress:
                    progress(f"{variant}: {object_id}")
                samples = sample_interactions(model, body, obj, gt["states"][pick], settings, num_points=num_points,
                                              prior=prior_model)
                if samples.report.get("fallback"):
                    # nothing passed: the filter kept the best-ranked anyway, as `sample` gives them to its
                    # user, so they count (dropping them would flatter the plausible rate and precision)
                    fallbacks[object_id] = fallbacks.get(object_id, 0) + 1
                with torch.no_grad():
                    joints.append(body(samples.params).joints)
                scores.append(samples.scores)
                params.append((gt["states"][pick], samples.params))
            merged = {k: np.concatenate([s[k] for s in scores]) for k in scores[0]}
            rows[object_id] = summarise(merged, torch.cat(joints), gt["joints"])
            all_scores[object_id] = {k: v.tolist() for k, v in merged.items()}
            samples_kept[(variant, object_id)] = params
        overall = weighted_mean(list(rows.values()))
        # draws (object, state) where no candidate passed the filter, per object
        result["variants"][variant] = {"overall": overall, "objects": rows, "scores": all_scores,
                                       "fallback_draws": fallbacks}
        # the paper's question is about articulated objects: their own summary, where the split has any
        moving = [rows[o] for o in result["articulated_objects"]]
        if moving:
            result["variants"][variant]["articulated"] = weighted_mean(moving)
    if keep_samples:
        result["_samples"] = samples_kept
    return result


# the data's own values, shown beside the metric they are the reference of
DATA_REFERENCE = {"apd_m": "data_apd_m", "coverage_m": "data_coverage_m"}


def summary_table(summaries: dict[str, dict], first_column: str, mark_best: bool = False) -> str:
    """A markdown table, one row per summary (a run's or an object's metrics), the metrics of
    HIGHER_IS_BETTER as columns, each followed by its data reference where the summaries have one.
    `mark_best`: each metric's best value in bold; APD is best nearest the data's own (a spread
    above the data's is noise, not diversity)."""
    metrics = [m for m in HIGHER_IS_BETTER if any(m in s for s in summaries.values())]
    columns = ["samples"]
    for m in metrics:
        columns.append(m)
        if any(DATA_REFERENCE.get(m) in s for s in summaries.values()):
            columns.append(DATA_REFERENCE[m])

    def badness(m: str, s: dict) -> float:
        if m == "apd_m" and "data_apd_m" in s:
            return abs(s[m] - s["data_apd_m"])
        return -s[m] if HIGHER_IS_BETTER[m] else s[m]

    best = {m: min(badness(m, s) for s in summaries.values() if m in s) for m in metrics}
    lines = [f"| {first_column} | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for name, summary in summaries.items():
        cells = []
        for c in columns:
            if c not in summary:
                cells.append("-")
            elif mark_best and c in best and len(summaries) > 1 and badness(c, summary) == best[c]:
                cells.append(f"**{summary[c]:.4g}**")
            else:
                cells.append(f"{summary[c]:.4g}")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _table(runs: dict[str, dict], variant: str, summary: str = "overall") -> str:
    """One row per run of the variant's `summary` ("overall" or "articulated"), best values in bold."""
    summaries = {name: r["variants"][variant].get(summary, {"samples": 0}) for name, r in runs.items()}
    return summary_table(summaries, "run", mark_best=True)


def _plots(runs: dict[str, dict], variant: str, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    metrics = ["plausible_rate", "penetration_depth_mm", "contact_value_mm", "apd_m", "coverage_m", "precision_m"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(3 * len(metrics), 3))
    for ax, m in zip(axes, metrics):
        # a metric a run lacks (no prior score, say) is no bar, not a bar at 0 that reads as the best
        ax.bar(list(runs), [r["variants"][variant]["overall"].get(m, np.nan) for r in runs.values()],
               color=["#4c8bf5", "#f5a04c", "#5cb85c", "#d9534f"][: len(runs)])
        ax.set_title(m, fontsize=9)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
    fig.tight_layout()
    fig.savefig(out / f"metrics_{variant}.png", dpi=120)
    plt.close(fig)
    written.append(f"metrics_{variant}.png")
    for key, label in (("penetration_depth", "penetration depth (m)"), ("contact_value", "contact value (m)")):
        fig, ax = plt.subplots(figsize=(5, 3))
        for name, r in runs.items():
            values = np.concatenate([np.asarray(s[key]) for s in r["variants"][variant]["scores"].values() if s] or [[]])
            ax.hist(values, bins=30, alpha=0.5, label=name)
        ax.set_xlabel(label)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"{key}_{variant}.png", dpi=120)
        plt.close(fig)
        written.append(f"{key}_{variant}.png")
    return written


def _sampled_at(model, sampling_options: dict) -> dict:
    """What the model's sampling defaults can set, as every variant resolves it: the options given,
    the model's own for the rest (`SampleSettings.for_model`)."""
    from chairs_gen.sampling import SampleSettings

    settings = SampleSettings(**sampling_options).for_model(model)
    return {field.name: getattr(settings, field.name) for field in dataclasses.fields(model.sampling)}


def _format_options(options: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in options.items())


def compare(runs: dict[str, str], data: str | os.PathLike, out: str | os.PathLike, *, split: str = "test", n: int = 16,
            variants=("plain", "guided+filtered"), seed: int = 0, progress=None, objects_in_recording: int = 3,
            prior: str | os.PathLike | None = None, filter_options: dict | None = None,
            sampling_options: dict | None = None) -> dict:
    """Evaluate every run on the same objects, seeds and counts; write report.md, plots, samples.rrd.
    `prior`, `filter_options` and `sampling_options` are `evaluate`'s, the same for every run (so
    that every run is sampled, and every filter ranks and keeps its candidates, the same way)."""
    from chairs_gen.files import atomic_directory, write_text
    from chairs_gen.sampling import load_checkpoint_for_sampling

    out = Path(out)
    for checkpoint in runs.values():  # every run's checkpoint loads before the first is evaluated (minutes)
        load_checkpoint_for_sampling(checkpoint)
    results = {}
    for name, checkpoint in runs.items():
        results[name] = evaluate(checkpoint, data, split=split, n=n, variants=variants, seed=seed, progress=progress,
                                 keep_samples=True, prior=prior, filter_options=filter_options,
                                 sampling_options=sampling_options)
    with atomic_directory(out) as tmp:
        lines = [f"# Comparison on {data} ({split} split, {n} samples per object, seed {seed})", ""]
        for name, checkpoint in runs.items():
            # each run's own defaults fill what sampling_options leave open, so say what each ran at
            lines.append(f"- **{name}**: `{checkpoint}`, sampled at {_format_options(results[name]['sampled_at'])}")
        if prior is not None:
            lines.append(f"- interaction prior (its score for every run; the filter ranks by it): `{prior}`")
        if sampling_options:
            lines.append(f"- sampling, every run: {_format_options(sampling_options)}")
        if any(VARIANTS[v]["filter"] for v in variants):
            options = _format_options(filter_options or {}) or "the defaults"
            ranking = "the prior's score" if prior is not None else "no prior (penetration and contact only)"
            lines.append(f"- filter: ranked with {ranking}; {options}")
        for variant in variants:
            lines += ["", f"## {variant}", "", _table(results, variant), ""]
            moving = next(iter(results.values()))["articulated_objects"]
            if moving:
                lines += [f"Articulated objects only ({', '.join(moving)}):", "",
                          _table(results, variant, "articulated"), ""]
            lines += [f"![{p}]({p})" for p in _plots(results, variant, tmp)]
        lines += ["", "Best values in bold. Metrics: see chairs_gen/eval/metrics.py. "
                      "Recording: samples.rrd (rows: runs; columns: objects)."]
        write_text(tmp / "report.md", "\n".join(lines) + "\n")
        _comparison_recording(tmp / "samples.rrd", results, data, split, variants[-1], objects_in_recording)
        public = {k: {kk: vv for kk, vv in v.items() if kk != "_samples"} for k, v in results.items()}
        write_text(tmp / "results.json", json.dumps(public, indent=1) + "\n")
    return results


def _comparison_recording(path: Path, results: dict, data, split: str, variant: str, count: int) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    from chairs_gen.body.load import load_body_model
    from chairs_gen.viz.objects import log_object
    from chairs_gen.viz.recording import recording
    from chairs_gen.viz.samples import plausibility_colors

    dataset = PreparedDataset(data, split, num_points=256)
    body = load_body_model(next(iter(results.values())).get("body"))
    faces = body.faces.cpu().numpy().astype(np.uint32)
    with recording(path, rrb.Blueprint(rrb.Spatial3DView(origin="/", name="runs"), collapse_panels=True)) as rec:
        for row, (name, result) in enumerate(results.items()):
            objects = result["objects"][:count]
            for col, object_id in enumerate(objects):
                cell = f"runs/{name}/{object_id}"
                rec.log(cell, rr.Transform3D(translation=[2.0 * col, 2.5 * row, 0.0]), static=True)
                samples = result["_samples"].get((variant, object_id))
                if not samples:
                    continue
                state, params = samples[0]
                log_object(rec, dataset.object(object_id), state, entity=f"{cell}/object", points=False)
                with torch.no_grad():
                    vertices = body(params).vertices.numpy()
                scores = {k: np.asarray(v)[: len(vertices)] for k, v in
                          result["variants"][variant]["scores"].get(object_id, {}).items()}
                colors = plausibility_colors(scores, len(vertices))
                for i, v in enumerate(vertices[:4]):
                    rec.log(f"{cell}/body_{i}", rr.Mesh3D(vertex_positions=v.astype(np.float32), triangle_indices=faces,
                                                          albedo_factor=colors[i]), static=True)
            # the run's name at the start of its row, in the 3D view itself
            rec.log(f"runs/{name}/label", rr.Points3D([[-1.2, 2.5 * row, 0.0]], labels=[name], radii=0.02,
                                                       show_labels=True), static=True)
