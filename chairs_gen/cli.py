"""chairs-gen: full-body SMPL-X poses interacting with articulated chairs, sofas and stools.

The command is thin: it parses arguments, calls library functions and prints results.

Bad input (`ChairsGenError`) ends with one line on stderr and exit code 2; warnings are one line
each, prefixed `warning:`.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import sys
import warnings

from chairs_gen import __version__
from chairs_gen.errors import ChairsGenError, ChairsGenWarning


class _Parser(argparse.ArgumentParser):
    """argparse's parser, with its errors one line (argparse prints the whole usage first, 20 lines for
    `sample`); subcommand parsers inherit it."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (`{self.prog} --help` lists the options)\n")


class _ListOption(argparse.Action):
    """A list option (nargs "*" or "+") that may also be given more than once: `--set a=1 --set b=2`
    reads as `--set a=1 b=2` (argparse's own nargs keeps only the last use, silently). The default
    stands only while the option is not given: `--variant filtered` is that one variant."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = getattr(namespace, self.dest)
        setattr(namespace, self.dest, [*([] if given is self.default or given is None else given), *values])


def _load(args):
    return _load_object(args.path, _loading(args))


def _load_object(path, loading: dict):
    """`objects.load_object` with `loading` (`LOADING_OPTIONS`), or, for one object's folder of a
    CHAIRS release (AHOI_ROOT/Meshes_wt/<id>), `data.chairs.load_chairs_object` (the data layer
    reads the release; objects cannot import it)."""
    from chairs_gen.data.chairs import chairs_object_folder, load_chairs_object
    from chairs_gen.objects import load_object

    if chairs_object_folder(path) is None:
        return load_object(path, **loading)
    ignored = [f"--{name.replace('_', '-')}" for name, default in (("scale", 1.0), ("part_labels", True))
               if loading.get(name, default) != default]
    if ignored:
        warnings.warn(f"{', '.join(ignored)} {'has' if len(ignored) == 1 else 'have'} no effect on a CHAIRS object "
                      "(metres, its parts named)", ChairsGenWarning)
    front = loading.get("front_axis")
    return load_chairs_object(path, up_axis=loading.get("up_axis"), front_axis=None if front == "auto" else front)


def _state(obj, args):
    from chairs_gen.objects import parse_state_args

    return obj.state(parse_state_args(args.state))


def cmd_objects_generate(args) -> int:
    from tqdm import tqdm

    from chairs_gen.objects.procedural import generate_objects, write_object

    written = []
    for obj in tqdm(generate_objects(args.n, args.seed, args.family), total=args.n, desc="objects", unit="obj",
                    disable=args.quiet):
        written.append(write_object(obj, args.out))
    articulated = sum(1 for path in written if json.loads((path / "object.json").read_text())["joints"])
    print(f"wrote {len(written)} objects ({articulated} articulated) to {args.out}")
    return 0


def cmd_objects_info(args) -> int:
    obj = _load(args)
    info = obj.info(_state(obj, args))
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['name']}  family: {info['family'] or '-'}  source: {info['source']}")
    print("parts:")
    for p in info["parts"]:
        print(f"  {p['name']:<22} {p['category']:<16} {p['vertices']:>6} vertices {p['faces']:>6} faces"
              f"{'' if p['watertight'] else '  (not watertight)'}")
        if "labels" in p:  # faces labelled from their geometry (a plain mesh's, an unnamed link's)
            print("    faces by category (area): " + ", ".join(f"{k} {v:.0%}" for k, v in p["labels"].items()))
    print("joints:")
    for j in info["joints"]:
        if j["type"] == "fixed":
            continue
        print(f"  {j['name']:<22} {j['type']:<10} axis {j['axis']}  [{j['lower']:.3f}, {j['upper']:.3f}]"
              f"  value {j['value']:.3f}  ({j['parent']} -> {j['child']})")
    if not any(j["type"] != "fixed" for j in info["joints"]):
        print("  none (rigid)")
    low, high = info["bbox"]
    print(f"bbox: [{low[0]:.3f}, {low[1]:.3f}, {low[2]:.3f}] .. [{high[0]:.3f}, {high[1]:.3f}, {high[2]:.3f}] m")
    seat = info["seat_height"]
    print(f"seat height: {seat:.3f} m" if seat is not None else "seat height: - (no surface above the origin)")
    return 0


def cmd_objects_view(args) -> int:
    from chairs_gen.viz import write_object_recording

    obj = _load(args)
    write_object_recording(args.rrd, obj, _state(obj, args), sweep=args.sweep, steps=args.steps)
    print(f"wrote {args.rrd}; open it with: rerun {args.rrd}")
    return 0


def cmd_body_build(args) -> int:
    from tqdm import tqdm

    from chairs_gen.body.open_body import NUM_PHENOTYPES, ensure_open_body, open_body_path

    existed = open_body_path().exists()
    with tqdm(total=NUM_PHENOTYPES, desc="open body", unit="body", disable=args.quiet or (existed and not args.force)) as bar:
        path = ensure_open_body(force=args.force, progress=bar.update)
    state = "kept the existing" if existed and not args.force else "built"
    print(f"{state} open body: {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def cmd_body_info(args) -> int:
    from chairs_gen.body import load_body_model

    info = load_body_model(args.body).info()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"body {info['name']}: {info['vertices']} vertices, {info['faces']} faces, {len(info['joints'])} joints, "
          f"{info['num_betas']} betas; stature at betas 0: {info['stature_m']:.3f} m")
    print("joints: " + " ".join(info["joints"]))
    print("vertex groups: " + ", ".join(f"{k} ({v})" for k, v in info["vertex_groups"].items()))
    return 0


def cmd_body_view(args) -> int:
    from chairs_gen.body import load_body_model
    from chairs_gen.sampling import load_samples
    from chairs_gen.viz.bodies import write_body_recording

    params = load_samples(args.params)[0]  # an SMPL-X .npz, or the samples `sample` wrote
    model = load_body_model(args.body)
    write_body_recording(args.rrd, model, params, spacing=args.spacing)
    print(f"wrote {args.rrd} ({params.batch_size} bodies); open it with: rerun {args.rrd}")
    return 0


def cmd_data_synth(args) -> int:
    from tqdm import tqdm

    from chairs_gen.body import load_body_model
    from chairs_gen.data import RECIPES, synthesize_dataset

    recipe = RECIPES[args.recipe]
    total = None if args.split else args.objects or recipe.objects  # a split's share is known only once drawn
    with tqdm(total=total, desc=f"{args.recipe} objects", unit="obj", disable=args.quiet) as bar:
        manifest = synthesize_dataset(args.recipe, args.out, load_body_model(args.body), objects=args.objects,
                                      per_object=args.per_object, seed=args.seed, workers=args.workers,
                                      splits=args.split, progress=lambda _: bar.update())
    _print_counts(args.out, manifest)
    return 0


def cmd_data_prepare(args) -> int:
    from tqdm import tqdm

    from chairs_gen.body import load_body_model
    from chairs_gen.data.prepare import DEFAULT_BODIES, prepare_dataset

    options = {"seed": args.seed}
    if args.source == "chairs":
        options.update(skip_bad_rows=args.skip_bad_rows, up_axis=args.up_axis, front_axis=args.front_axis)
    else:
        options.update(alignment=args.alignment, stride=args.stride)
    body = load_body_model(args.body or DEFAULT_BODIES[args.source])
    with tqdm(desc=f"{args.source} objects", unit="obj", disable=args.quiet) as bar:
        manifest = prepare_dataset(args.source, args.root, args.out, body, force=args.force,
                                   progress=lambda _: bar.update(), **options)
    _print_counts(args.out, manifest)
    return 0


def _print_counts(out, manifest: dict) -> None:
    counts = manifest["counts"]
    print(f"wrote {out}: {sum(counts.values())} interactions (train {counts['train']}, val {counts['val']}, "
          f"test {counts['test']}) on {len(manifest['objects'])} objects")


def cmd_data_info(args) -> int:
    from collections import Counter

    import numpy as np

    from chairs_gen.data import read_manifest

    manifest = read_manifest(args.dir)
    families, programs = Counter(), Counter()
    family_of = {entry["id"]: entry["family"] for entry in manifest["objects"]}
    for shard in manifest["shards"]:
        families[family_of[shard["object_id"]]] += shard["count"]
        with np.load(f"{args.dir}/{shard['file']}", allow_pickle=False) as data:
            programs.update(data["program"].tolist())
    info = {"recipe": manifest["recipe"], "seed": manifest["seed"], "body": manifest["body"],
            "counts": manifest["counts"], "objects": len(manifest["objects"]),
            "articulated_objects": sum(e["articulated"] for e in manifest["objects"]),
            "families": dict(sorted(families.items())), "programs": dict(sorted(programs.items()))}
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{args.dir}: recipe {info['recipe']} (seed {info['seed']}, body {info['body']}), {info['objects']} objects "
          f"({info['articulated_objects']} articulated)")
    print("split: " + ", ".join(f"{k} {v}" for k, v in info["counts"].items()))
    print("family: " + ", ".join(f"{k} {v}" for k, v in info["families"].items()))
    print("program: " + ", ".join(f"{k} {v}" for k, v in info["programs"].items()))
    return 0


def _dataset_object(object_id: str, root: str = "datasets") -> str | None:
    """The folder of the prepared datasets' object `object_id` under `root` (the design's
    datasets/<name>/), where exactly one dataset there holds it; None where none does."""
    from pathlib import Path

    found = sorted(str(p) for p in Path(root).glob(f"*/objects/{object_id}")
                   if p.is_dir() and (p.parent.parent / "manifest.json").is_file())
    if len(found) > 1:
        datasets = ", ".join(f"{Path(f).parent.parent}:{object_id}" for f in found)
        raise ChairsGenError(f"{object_id}: an object of several prepared datasets; give one of {datasets}")
    return found[0] if found else None


def _load_sample_object(args):
    """--object: a URDF, an object folder, a mesh, DATASET_DIR:OBJECT_ID of a prepared dataset, or
    an OBJECT_ID of the one dataset under datasets/ that holds it."""
    from pathlib import Path

    from chairs_gen.objects.state import parse_state_args

    path = args.object
    if not Path(path).exists() and ":" not in path and "/" not in path:
        path = _dataset_object(path) or path
    head, sep, tail = path.rpartition(":")
    if sep and Path(head, "manifest.json").is_file():
        from chairs_gen.data.prepared import read_manifest

        read_manifest(head)  # a damaged dataset says so, rather than "no object"
        path = str(Path(head) / "objects" / tail)
        if not Path(path).is_dir():
            raise ChairsGenError(f"{head}: no object {tail!r} in this prepared dataset")
    obj = _load_object(path, _loading(args))
    return obj, obj.state(parse_state_args(args.state))


# `load_object`'s options, as the CLI names them (`_loading_arguments`); `sample` records them for `view`
LOADING_OPTIONS = ("up_axis", "front_axis", "scale", "part_labels")
AXES = ("x", "y", "z", "-x", "-y", "-z")  # the --up-axis / --front-axis choices (`objects.mesh.AXES`)


def _loading(args) -> dict:
    """The `LOADING_OPTIONS` given on the command line (None where `view` leaves one to the record)."""
    return {name: getattr(args, name) for name in LOADING_OPTIONS}
# `sample`'s options that only the filter reads: SampleSettings fields, each its own --flag
FILTER_ONLY_OPTIONS = ("oversample", "max_rounds", "selection", "prior_weight", "repair", "max_penetration",
                       "max_contact", "max_prior_score")


def _warn_unused_filter_options(args, without: str) -> None:
    """Where nothing is filtered, a filter option set away from its default would be silently
    ignored: say so. `without`: what leaves the filter off ("with --no-filter")."""
    from chairs_gen.sampling import SampleSettings

    defaults = SampleSettings()  # where the parser takes these options' defaults from
    given = ["--" + name.replace("_", "-") for name in FILTER_ONLY_OPTIONS
             if hasattr(args, name) and getattr(args, name) != getattr(defaults, name)]
    if given:
        warnings.warn(f"{', '.join(given)} {'has' if len(given) == 1 else 'have'} no effect {without}",
                      ChairsGenWarning)


def _warn_unused_sampler_options(args) -> None:
    """`sample`'s sampler options that the other options leave without effect."""
    from chairs_gen.sampling import SampleSettings

    defaults = SampleSettings()
    if args.sampler == "ddpm" and args.steps is not None:
        warnings.warn("--steps has no effect with --sampler ddpm (it runs every step of the model's schedule)",
                      ChairsGenWarning)
    given = [flag for flag, changed in (("--guidance-scale", args.guidance_scale != defaults.guidance_scale),
                                        ("--guidance-min-alpha-cumprod", args.guidance_min_alpha_cumprod is not None))
             if changed]
    if given and not args.guidance:
        warnings.warn(f"{', '.join(given)} {'has' if len(given) == 1 else 'have'} no effect without --guidance",
                      ChairsGenWarning)


def _warn_filter_options_without_filtered_variant(args) -> None:
    if not any("filtered" in variant for variant in args.variant):
        _warn_unused_filter_options(args, "without a filtered --variant")


def cmd_sample(args) -> int:
    from chairs_gen.sampling import SampleSettings, load_sampling_models, sample_interactions, settings_metadata

    if args.screenshot and not args.rrd:
        raise ChairsGenError("--screenshot renders the recording: give --rrd too")
    if args.trajectory and not args.rrd:
        warnings.warn("--trajectory logs the denoising steps to the recording; without --rrd there is none",
                      ChairsGenWarning)
    if not args.filter:
        _warn_unused_filter_options(args, "with --no-filter")
    _warn_unused_sampler_options(args)
    obj, state = _load_sample_object(args)
    # without the filter, a prior is loaded only to score the samples where one is given
    use_prior = not args.no_prior and (args.filter or args.prior is not None)
    models = load_sampling_models(args.checkpoint, args.prior, args.body, use_prior=use_prior)
    model, num_points, body, prior = models.model, models.num_points, models.body, models.prior
    settings = SampleSettings(n=args.n, interaction=args.interaction, sampler=args.sampler, steps=args.steps,
                              cfg_scale=args.cfg_scale, guidance=args.guidance, guidance_scale=args.guidance_scale,
                              guidance_min_alpha_cumprod=args.guidance_min_alpha_cumprod,
                              temperature=args.temperature, translation_temperature=args.translation_temperature,
                              point_samples=args.point_samples or SampleSettings.point_samples,
                              filter=args.filter, oversample=args.oversample, max_rounds=args.max_rounds,
                              max_penetration=args.max_penetration,
                              max_body_penetration=args.max_penetration, max_contact=args.max_contact,
                              max_prior_score=args.max_prior_score, selection=args.selection,
                              prior_weight=args.prior_weight, repair=args.repair,
                              refine=args.refine,
                              seed=args.seed, trajectory=args.trajectory).for_model(model)
    say = (lambda message: None) if args.quiet else (lambda message: print(message, file=sys.stderr))
    samples = sample_interactions(model, body, obj, state, settings, num_points=num_points, prior=prior, progress=say)
    samples.metadata = {"object": obj.name, "object_source": obj.source,
                        "object_loading": _loading(args),
                        # the inverse takes the bodies into the file's own frame (its root link's, for a URDF)
                        "canonical_from_source": obj.canonical_from_source(state).tolist(),
                        "state": obj.state_dict(state),
                        "checkpoint": str(models.checkpoint), "prior": str(models.prior_dir) if prior else None,
                        "body": body.name, "settings": settings_metadata(settings)}
    report = samples.report
    dropped = ", ".join(f"{k} {v}" for k, v in report["dropped"].items()) or "none"
    if sum(report["dropped"].values()) > report["drawn"] - report["passed"]:
        dropped += "; one can fail several"
    rounds = f" in {report['rounds']} rounds" if report["rounds"] > 1 else ""
    centred = f" ({report['centred']} of them cluster centres)" if "centred" in report else ""
    repaired = f", moved {report['repaired']} out of or back to the object" if "repaired" in report else ""
    print(f"drew {report['drawn']}{rounds}{repaired}, dropped {report['drawn'] - report['passed']} ({dropped}), "
          f"kept {report['kept']}{centred}")
    if args.interaction is None and set(report["interactions"]) != {"none"}:
        kinds = collections.Counter(report["interactions"])
        print("kept interactions: " + ", ".join(f"{name} {count}" for name, count in kinds.most_common()))
    if report["fallback"]:
        print(f"warning: no candidate passed the filter; kept the best {report['kept']} anyway (they are over "
              f"the thresholds: see their scores)", file=sys.stderr)
    elif report["kept"] < settings.n:
        print(f"warning: only {report['kept']} of {settings.n} passed the filter; raise --oversample, "
              f"--max-rounds or the thresholds", file=sys.stderr)
    samples.save(args.out)
    print(f"wrote {args.out}")
    if args.rrd:
        from chairs_gen.viz.samples import write_samples_recording

        trajectory = [model.decode(step) for step in samples.trajectory] if samples.trajectory else None
        write_samples_recording(args.rrd, obj, state, body, samples.params, samples.scores, overlay=args.overlay,
                                trajectory=trajectory, labels=report["interactions"],
                                title=f"{obj.name}: {report['kept']} samples")
        _announce_recording(args.rrd, args.spawn, args.screenshot)
    return 0


def _viewer() -> tuple[str | None, str]:
    """The rerun viewer `--spawn` starts, or None and why it cannot start here."""
    from chairs_gen.viz.recording import viewer_executable

    viewer = viewer_executable()
    if viewer is None:
        return None, "no rerun viewer installed"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return None, "no display: $DISPLAY and $WAYLAND_DISPLAY are unset"
    return viewer, ""


def _announce_recording(path, spawn: bool, screenshot=None) -> None:
    import subprocess

    if screenshot:
        from chairs_gen.viz.recording import screenshot as take_screenshot

        if not take_screenshot(path, screenshot):
            warnings.warn(f"{screenshot}: the viewer shot before the scene was drawn, three times; run it again",
                          ChairsGenWarning)
        print(f"wrote {screenshot} (the viewer, headless)")
    if spawn:
        viewer, why_not = _viewer()
        if viewer:
            subprocess.Popen([viewer, str(path)])
            print(f"wrote {path}; opened the viewer")
            return
        print(f"wrote {path}; the viewer cannot start here ({why_not}); open it with: rerun {path}")
    else:
        print(f"wrote {path}; open it with: rerun {path}")


def _recorded_loading(metadata: dict, path: str) -> dict:
    """The `LOADING_OPTIONS` a samples file recorded ({} for files from before they were)."""
    recorded = metadata.get("object_loading") or {}
    valid = (isinstance(recorded, dict) and set(recorded) <= set(LOADING_OPTIONS)
             and recorded.get("up_axis") in (None, *AXES) and recorded.get("front_axis") in (None, *AXES, "auto")
             and isinstance(recorded.get("scale", 1.0), (int, float)) and recorded.get("scale", 1.0) > 0
             and recorded.get("part_labels", True) in (True, False))
    if not valid:
        raise ChairsGenError(f"{path}: its object_loading metadata is not valid ({recorded!r})")
    return dict(recorded)


def cmd_view(args) -> int:
    from chairs_gen.body import load_body_model
    from chairs_gen.body.load import spec_of_model_name
    from chairs_gen.sampling import load_samples
    from chairs_gen.viz.samples import write_samples_recording

    params, scores, metadata = load_samples(args.samples)
    source = args.object or metadata.get("object_source")
    if not source:
        raise ChairsGenError(f"{args.samples}: no object recorded; give --object")
    # read as the samples were drawn (its axes, scale and labels), but for the options given here
    loading = {**_recorded_loading(metadata, args.samples),
               **{name: value for name, value in _loading(args).items() if value is not None}}
    obj = _load_object(source, loading)
    state = obj.state(metadata.get("state") or {})
    body = load_body_model(args.body or spec_of_model_name(metadata.get("body")))
    write_samples_recording(args.rrd, obj, state, body, params, scores, overlay=args.overlay,
                            labels=metadata.get("report", {}).get("interactions"),
                            title=f"{obj.name}: {params.batch_size} samples")
    _announce_recording(args.rrd, args.spawn, args.screenshot)
    return 0


def cmd_evaluate(args) -> int:
    from tqdm import tqdm

    from chairs_gen.eval.evaluate import evaluate, summary_table
    from chairs_gen.files import write_json
    from chairs_gen.train.checkpoint import read_config

    if read_config(args.checkpoint).get("kind") == "prior":
        return _evaluate_prior(args)
    if args.plausible_negatives:
        raise ChairsGenError("--plausible-negatives measures an interaction prior; this checkpoint is a diffusion model")
    _warn_filter_options_without_filtered_variant(args)
    with tqdm(desc="evaluate", unit="set", disable=args.quiet) as bar:  # closed (its line ended) on an error too
        result = evaluate(args.checkpoint, args.data, split=args.split, n=args.n, variants=args.variant,
                          prior=_evaluation_prior(args, args.checkpoint), seed=args.seed, progress=lambda _: bar.update(),
                          filter_options=_filter_options(args), sampling_options=_sampling_options(args))
    for variant, values in result["variants"].items():
        rows = {**values["objects"], "all objects": values["overall"]}
        if "articulated" in values:
            rows["articulated objects"] = values["articulated"]
        print(f"\n{variant}\n" + summary_table(rows, "object"))
        if values["fallback_draws"]:
            draws = sum(values["fallback_draws"].values())
            warnings.warn(f"{variant}: in {draws} draw(s) nothing passed the filter "
                          f"({', '.join(values['fallback_draws'])}); their best-ranked samples count", ChairsGenWarning)
    if args.json:
        write_json(args.json, {k: v for k, v in result.items()})
        print(f"wrote {args.json}")
    return 0


def _evaluate_prior(args) -> int:
    """An interaction prior's checkpoint: how well its score separates the split's real pairs from
    perturbed ones (AUROC), the paper's evaluation of the prior."""
    from chairs_gen.eval.prior import NEGATIVES_SEED, evaluate_prior
    from chairs_gen.files import write_json

    if args.prior or args.no_prior:
        raise ChairsGenError("--prior and --no-prior go with a diffusion --checkpoint; this checkpoint is itself a prior")
    if _sampling_options(args):
        raise ChairsGenError("--steps, --temperature, --translation-temperature and --point-samples go with a "
                             "diffusion --checkpoint; a prior is not sampled")
    result = evaluate_prior(args.checkpoint, args.data, args.split, seed=NEGATIVES_SEED + args.seed,
                            progress=not args.quiet, plausible_negatives=args.plausible_negatives)
    print(f"prior on the {result['split']} split: {result['pairs']} pairs, AUROC {result['auroc']:.3f}, "
          f"mean score real {result['score_real']:.3f}, perturbed {result['score_perturbed']:.3f}")
    if args.plausible_negatives:
        def against(value):
            return "-" if value is None else f"{value:.3f}"

        print("object | pairs | AUROC | negatives still plausible | AUROC against the implausible ones | "
              "against the plausible ones")
        for name, row in [*result["objects"].items(), ("all", result)]:
            print(f"{name} | {row['pairs']} | {row['auroc']:.3f} | {row['negatives_plausible']:.1%} | "
                  f"{against(row['auroc_implausible_negatives'])} | {against(row['auroc_plausible_negatives'])}")
        print(f"(real pairs passing the same criterion: {result['real_plausible']:.1%})")
    if args.json:
        write_json(args.json, {"checkpoint": str(args.checkpoint), "data": str(args.data), **result})
        print(f"wrote {args.json}")
    return 0


def cmd_compare(args) -> int:
    from tqdm import tqdm

    from chairs_gen.eval.evaluate import compare

    runs = {}
    for item in args.run:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ChairsGenError(f"--run {item!r}: expected NAME=CHECKPOINT")
        if name in runs:
            raise ChairsGenError(f"--run {item!r}: the name {name!r} is given twice")
        runs[name] = path
    _warn_filter_options_without_filtered_variant(args)
    prior = _evaluation_prior(args, next(iter(runs.values())))
    with tqdm(desc="compare", unit="set", disable=args.quiet) as bar:
        compare(runs, args.data, args.out, split=args.split, n=args.n, variants=args.variant, seed=args.seed,
                progress=lambda _: bar.update(), prior=prior, filter_options=_filter_options(args),
                sampling_options=_sampling_options(args))
    print(f"wrote {args.out}/report.md, plots and samples.rrd")
    return 0


def cmd_data_view(args) -> int:
    import numpy as np
    import torch

    from chairs_gen.body import load_body_model
    from chairs_gen.body.load import spec_of_model_name
    from chairs_gen.data import PreparedDataset, read_manifest
    from chairs_gen.viz.samples import write_samples_recording

    manifest = read_manifest(args.dir)
    dataset = PreparedDataset(args.dir, args.split, num_points=256)
    ids = sorted({object_id for object_id, _ in dataset.rows})
    if not ids:
        raise ChairsGenError(f"{args.dir}: the {args.split!r} split is empty")
    object_id = args.object or ids[0]
    if object_id not in ids:
        elsewhere = next((o.get("split") for o in manifest["objects"] if o.get("id") == object_id), None)
        where = (f" (it is in the {elsewhere} split: --split {elsewhere})" if elsewhere
                 else f"; objects: {', '.join(ids)}")
        raise ChairsGenError(f"{args.dir}: no object {object_id!r} in the {args.split} split{where}")
    rows = [i for i, (o, _) in enumerate(dataset.rows) if o == object_id][: args.n]
    params = dataset.body_params().map(lambda t: t[torch.tensor(rows)])
    data = dataset.shards[object_id]
    states = torch.as_tensor(np.stack([data["joint_values"][dataset.rows[i][1]] for i in rows]))
    body = load_body_model(args.body or spec_of_model_name(manifest.get("body")))
    programs = [str(data["program"][dataset.rows[i][1]]) for i in rows]
    write_samples_recording(args.rrd, dataset.object(object_id), states, body, params, None, labels=programs,
                            title=f"{object_id}: {len(rows)} ground-truth interactions ({', '.join(sorted(set(programs)))})")
    _announce_recording(args.rrd, False, args.screenshot)
    return 0


def cmd_demo(args) -> int:
    from pathlib import Path

    from chairs_gen.demo import print_summary, run_demo

    say = (lambda message: None) if args.quiet else (lambda message: print(f"sampling {message}", file=sys.stderr))
    rows, seconds = run_demo(args.rrd, n=args.n, seed=args.seed, progress=say)
    print_summary(rows, seconds, Path(args.rrd))
    return 0


def cmd_train(args) -> int:
    from chairs_gen.train import run_training

    overrides = {}
    for item in args.set:
        key, sep, value = item.partition("=")
        if not sep or "." not in key:
            raise ChairsGenError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. train.steps=100")
        overrides[key] = _toml_value(value)
    metrics = run_training(args.kind, args.config, data=args.data, out=args.out, resume=args.resume, init=args.init,
                           progress=not args.quiet, overrides=overrides)
    if metrics:
        print("last: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in metrics.items()))
    return 0


def cmd_ensemble(args) -> int:
    from chairs_gen.train.checkpoint import save_prior_ensemble

    out = save_prior_ensemble(args.members, args.out)
    print(f"{out}: an interaction prior scoring with the mean of {len(args.members)} members")
    return 0


def _toml_value(text: str):
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare string


def _int_at_least(text: str, low: int, words: str) -> int:
    value = int(text)
    if value < low:
        raise argparse.ArgumentTypeError(f"must be {words}, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _int_at_least(text, 1, "positive")


def _non_negative_int(text: str) -> int:
    return _int_at_least(text, 0, "0 or more")


def _finite_float(text: str, low: float = -math.inf, low_included: bool = True) -> float:
    """A finite float at or above `low` (above it, without `low_included`), else an argparse error."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < low or (value == low and not low_included):
        bound = "" if low == -math.inf else f" {'>=' if low_included else '>'} {low:g}"
        raise argparse.ArgumentTypeError(f"must be a finite number{bound}, got {text}")
    return value


def _positive_float(text: str) -> float:
    return _finite_float(text, 0.0, low_included=False)


def _non_negative_float(text: str) -> float:
    return _finite_float(text, 0.0)


def _at_least_one(text: str) -> float:
    return _finite_float(text, 1.0)


def _object_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", help="URDF file, object folder (object.urdf + object.json, or a PartNet-Mobility "
                                     "folder's mobility.urdf) or mesh (OBJ/PLY/STL/GLB)")
    parser.add_argument("--state", nargs="*", action=_ListOption, metavar="NAME=VALUE", default=[],
                        help="articulation state (rad or m); unnamed joints stay at their default")
    _loading_arguments(parser)


def _loading_arguments(parser: argparse.ArgumentParser, recorded: bool = False) -> None:
    """How an object file is read (`objects.load_object`, `LOADING_OPTIONS`); `recorded`: the
    defaults are the options a samples file recorded (`view`)."""
    as_recorded = "; default: as the samples were drawn" if recorded else ""
    parser.add_argument("--up-axis", choices=AXES,
                        help="the object's axis that points up (meshes; a URDF's root link; default z, y for "
                             f"glTF/GLB: its convention){as_recorded}")
    parser.add_argument("--front-axis", choices=[*AXES, "auto"],
                        help="the object's axis a seated person faces (meshes; a URDF's root link), or auto: "
                             "away from its back (default: x, z for glTF/GLB; with a warning where its back "
                             f"says otherwise){as_recorded}")
    parser.add_argument("--scale", type=_positive_float, default=None if recorded else 1.0,
                        help=f"multiply coordinates by this (e.g. 0.001 for mm){as_recorded}")
    _part_labels_argument(parser, default=None if recorded else True)


def _part_labels_argument(parser: argparse.ArgumentParser, default: bool | None = True) -> None:
    parser.add_argument("--part-labels", action=argparse.BooleanOptionalAction, default=default,
                        help="objects that name no seat (plain meshes; URDFs whose link names and semantics.txt "
                             "name none): label each face of their unnamed links (and base_link) seat, back, arm or "
                             "base by where it lies against the seat, as the model's object encoder reads them "
                             "(default); --no-part-labels: names only, unnamed faces 'other'")


def _screenshot_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--screenshot", metavar="PNG",
                        help="also render the recording in the rerun viewer, headless, into this PNG (to look at "
                             "on a machine without a display; needs Vulkan: Debian's libvulkan1, mesa-vulkan-drivers)")


def _prior_arguments(parser: argparse.ArgumentParser, help: str) -> None:
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--prior", help=help)
    group.add_argument("--no-prior", action="store_true",
                       help="no interaction prior: no prior score, and the filter ranks by penetration and contact only")


def _evaluation_prior(args, checkpoint: str) -> str | None:
    """`evaluate`'s and `compare`'s prior, as `sample` chooses it: --prior, none with --no-prior,
    else the shipped one where it scores the body `checkpoint` was trained with."""
    from chairs_gen.sampling import shipped_prior_for
    from chairs_gen.train.checkpoint import read_config

    if args.no_prior or args.prior:
        return args.prior
    shipped = shipped_prior_for(read_config(checkpoint).get("model", {}).get("data", {}).get("body") or "open")
    return str(shipped) if shipped else None


def _body_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--body", default=None, help="open (default) | smplx[:PATH][:GENDER]")


def _quiet_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _filter_selection_arguments(parser: argparse.ArgumentParser, defaults) -> None:
    """How the filter draws and keeps candidates (`sample`, and the filtered variants of `evaluate`
    and `compare`)."""
    from chairs_gen.sampling import SELECTIONS

    parser.add_argument("--oversample", type=_at_least_one, default=defaults.oversample,
                        help="candidates drawn per kept sample, each round (filter; default %(default)g)")
    parser.add_argument("--max-rounds", type=_positive_int, default=defaults.max_rounds,
                        help="while fewer than --n have passed the filter, draw another round of candidates, up to "
                             "this many rounds in all (1: a single round; default %(default)s)")
    parser.add_argument("--selection", choices=list(SELECTIONS), default=defaults.selection,
                        help="which passing candidates to keep: 'best': the --n best ranked; 'diverse': the --n that "
                             "together stand closest (mean joint distance) to every candidate drawn (k-medoids: as "
                             "plausible, and as varied as the data); 'centres' (the default): each of the diverse "
                             "--n replaced by the centre of the candidates nearest it (their mean, moved toward their "
                             "geometric median), moved out of the object or back onto it, where that passes the "
                             "filter (nearer the data's poses)")
    parser.add_argument("--prior-weight", type=_non_negative_float, default=defaults.prior_weight,
                        help="with a prior, 'diverse' and 'centres' count each candidate exp(-this x its prior "
                             "score) times, leaning toward the data-like ones (0: all alike; default %(default)g)")
    parser.add_argument("--repair", action="store_true", default=defaults.repair,
                        help="move the candidates that the filter would drop for penetration out of the object "
                             "(50 steps of penetration removal), those it would drop only for floating up to 10 cm "
                             "off it back to it (a rigid shift), and keep them in the pool where they then pass")


def _sampling_arguments(parser: argparse.ArgumentParser, defaults) -> None:
    parser.add_argument("--steps", type=_positive_int,
                        help="DDIM steps (default: the model's own, in its config's [model.sampling]; 20 if it names "
                             "none)")
    parser.add_argument("--temperature", type=_positive_float,
                        help="scale of the sampler's noise on the body's rotations and shape, and on its translation "
                             "unless --translation-temperature or the model says otherwise (below 1: nearer the "
                             "data, less spread; default: the model's own, in its config's [model.sampling]; 1 if "
                             "it names none)")
    parser.add_argument("--translation-temperature", type=_positive_float,
                        help="scale of the sampler's noise on the body's translation alone (default: the model's; "
                             "where it names none, the temperature: --temperature, else the model's)")
    parser.add_argument("--point-samples", type=_positive_int,
                        help="samples of the object's surface points the candidates are split over (the model reads "
                             "one per candidate; several keep the draws from hinging on one, which helps meshes: "
                             f"README, 'Sampling for your own chair'; default {defaults.point_samples})")


SAMPLING_OPTIONS = ("steps", "temperature", "translation_temperature", "point_samples")


def _sampling_options(args) -> dict:
    """What `_sampling_arguments` parsed, as `evaluate`'s `sampling_options` (left out: the model's)."""
    return {name: getattr(args, name) for name in SAMPLING_OPTIONS if getattr(args, name) is not None}


def _filter_options(args) -> dict:
    """What `_filter_selection_arguments` parsed, as `evaluate`'s `filter_options`."""
    return {"selection": args.selection, "oversample": args.oversample, "max_rounds": args.max_rounds,
            "prior_weight": args.prior_weight, "repair": args.repair}


def build_parser() -> argparse.ArgumentParser:
    from chairs_gen.objects.procedural import FAMILIES
    from chairs_gen.sampling import SAMPLERS, SampleSettings

    parser = _Parser(prog="chairs-gen", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"chairs-gen {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    objects = commands.add_parser("objects", help="articulated objects: generate, inspect, view",
                                  description="Articulated sittable objects.")
    sub = objects.add_subparsers(dest="objects_command", required=True, metavar="SUBCOMMAND")

    gen = sub.add_parser("generate", help="write procedural objects (URDF + meshes + metadata)",
                         description="Generate procedural articulated objects into DIR/<object_id>/.")
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument("--n", type=_positive_int, required=True, help="number of objects")
    gen.add_argument("--seed", type=_non_negative_int, default=0, help="random seed (same seed, same objects)")
    gen.add_argument("--family", nargs="+", action=_ListOption, choices=sorted(FAMILIES),
                     help="families to cycle through (default: all)")
    _quiet_argument(gen)
    gen.set_defaults(func=cmd_objects_generate, folder_outputs=("out",))

    info = sub.add_parser("info", help="parts, joints, bounding box and seat height",
                          description="Print an object's parts, joints, bounding box and seat height at a state.")
    _object_arguments(info)
    info.add_argument("--json", action="store_true",
                      help="one JSON object with keys parts, joints, bbox, seat_height, family")
    info.set_defaults(func=cmd_objects_info)

    view = sub.add_parser("view", help="log an object to a rerun recording",
                          description="Log an object (parts coloured by category, Z up) to an .rrd file.")
    _object_arguments(view)
    view.add_argument("--rrd", required=True, help="output recording (.rrd)")
    view.add_argument("--sweep", metavar="JOINT", help="move this joint through its range over a timeline")
    view.add_argument("--steps", type=_positive_int, default=30, help="sweep steps (default 30)")
    view.set_defaults(func=cmd_objects_view, file_outputs=("rrd",))

    body = commands.add_parser("body", help="body models: build the open body, inspect, view",
                               description="SMPL-X-structured body models (the open anny-derived body, or SMPL-X files).")
    bsub = body.add_subparsers(dest="body_command", required=True, metavar="SUBCOMMAND")
    build = bsub.add_parser("build", help="build and cache the open body from anny",
                            description="Build the open body (anny-derived, SMPL-X structured) into the cache.")
    build.add_argument("--force", action="store_true", help="rebuild even if the cached file exists")
    _quiet_argument(build)
    build.set_defaults(func=cmd_body_build)
    binfo = bsub.add_parser("info", help="joint names, vertex and face counts, stature",
                            description="Print a body model's joints, sizes and stature at betas 0.")
    _body_argument(binfo)
    binfo.add_argument("--json", action="store_true", help="one JSON object")
    binfo.set_defaults(func=cmd_body_info)
    bview = bsub.add_parser("view", help="log bodies from a parameters file to a rerun recording",
                            description="Log the bodies of an SMPL-X parameters .npz to an .rrd file.")
    bview.add_argument("params", help=".npz with SMPL-X keys (transl, global_orient, body_pose, ...)")
    bview.add_argument("--rrd", required=True, help="output recording (.rrd)")
    _body_argument(bview)
    bview.add_argument("--spacing", type=_finite_float, default=1.0, help="metres between bodies along +Y (0: overlaid)")
    bview.set_defaults(func=cmd_body_view, file_outputs=("rrd",))

    data = commands.add_parser("data", help="datasets: synthesise, prepare real releases, inspect",
                               description="Prepared interaction datasets.")
    dsub = data.add_subparsers(dest="data_command", required=True, metavar="SUBCOMMAND")
    synth = dsub.add_parser("synth", help="generate a synthetic interaction dataset (resumable)",
                            description="Generate a synthetic interaction dataset with a recipe; completed "
                                        "object shards are kept, so an interrupted run resumes.")
    # the names of chairs_gen.data.RECIPES, spelled out so that --help does not import torch
    synth.add_argument("--recipe", required=True, choices=["chairs-like", "couch-like", "articulated-test"],
                       help="chairs-like: 60 procedural objects split 70/10/20 (the default dataset); "
                            "couch-like: 4 rigid objects, all for training; articulated-test: 16 articulated "
                            "objects no chairs-like dataset of the same seed holds, all for testing")
    synth.add_argument("--out", help="output folder (default: datasets/RECIPE, where training/*.toml's [data] dir "
                                      "looks for chairs-like)")
    synth.add_argument("--objects", type=_positive_int, help="number of objects (recipe default)")
    synth.add_argument("--per-object", type=_positive_int, help="interactions per object (recipe default)")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--split", nargs="+", action=_ListOption, choices=["train", "val", "test"],
                       help="build only these splits' objects (repeatable; default: all): each shard is the one "
                            "the full build writes, and a later run (another --split, or none) adds to the dataset")
    synth.add_argument("--workers", type=_positive_int, default=min(2, os.cpu_count() or 1),
                       help="processes generating object shards in parallel, sharing the torch threads "
                            "(default: min(2, CPUs)); the result is deterministic by seed for a given number "
                            "of workers and threads")
    _body_argument(synth)
    _quiet_argument(synth)
    synth.set_defaults(func=cmd_data_synth, folder_outputs=("out",), default_out=lambda a: f"datasets/{a.recipe}")
    prepare = dsub.add_parser("prepare", help="convert a CHAIRS or COUCH release into a prepared dataset",
                              description="Convert a real dataset release, read in its exact layout, into the "
                                          "prepared format (canonical frame, URDF objects, sharded npz). "
                                          "See datasets/chairs/README.md and datasets/couch/README.md.")
    prepare.add_argument("source", choices=["chairs", "couch"])
    prepare.add_argument("--root", required=True, help="the release folder (CHAIRS: with AHOI_ROOT/ and DATA_FOLDER/; "
                                                       "COUCH: with objects/, betas/ and the MoCap npz files)")
    prepare.add_argument("--out", help="output folder (must not exist or be empty, unless --force; default: "
                                       "datasets/SOURCE/prepared, beside the dataset's card)")
    prepare.add_argument("--body", default=None,
                         help="body model for the subjects' pelvis joints (default smplx::male, the model both "
                              "releases were fitted with; set CHAIRS_GEN_SMPLX_DIR or give smplx:PATH:male)")
    prepare.add_argument("--seed", type=int, default=0, help="seed of the object split (CHAIRS)")
    prepare.add_argument("--force", action="store_true", help="replace a non-empty --out")
    prepare.add_argument("--skip-bad-rows", action="store_true", help="CHAIRS: drop rows with NaN/inf values "
                                                                      "instead of stopping")
    prepare.add_argument("--up-axis", choices=AXES,
                         help="CHAIRS: object axis that points up (default: found from base -> seat)")
    prepare.add_argument("--front-axis", choices=AXES,
                         help="CHAIRS: object axis a seated person faces (default: found from back -> seat)")
    prepare.add_argument("--alignment", help="COUCH: scan alignment, the official visualize_utils.py or JSON "
                                             "{session: {subject: {chair: {angle: [3]}}}}")
    prepare.add_argument("--stride", type=_positive_int, default=5, help="COUCH: keep every STRIDE-th frame")
    _quiet_argument(prepare)
    prepare.set_defaults(func=cmd_data_prepare, folder_outputs=("out",),
                         default_out=lambda a: f"datasets/{a.source}/prepared")
    demo = commands.add_parser("demo", help="sample the shipped models on a few procedural chairs -> demo.rrd",
                               description="Generate a few procedural objects (articulated ones at two states), "
                                           "sample with the shipped models, filter, write a recording and print "
                                           "a summary.")
    demo.add_argument("--rrd", default="demo.rrd")
    demo.add_argument("--n", type=_positive_int, default=4, help="samples per object and state")
    demo.add_argument("--seed", type=int, default=0)
    _quiet_argument(demo)
    demo.set_defaults(func=cmd_demo, file_outputs=("rrd",))
    sample = commands.add_parser("sample", help="sample human poses for an object and its articulation state",
                                 description="Sample SMPL-X bodies interacting with an object: diffusion model "
                                             "(+ classifier-free and physics guidance), plausibility filter "
                                             "(penetration, contact, interaction prior), optional refinement.")
    defaults = SampleSettings()  # one source of the sampling defaults
    sample.add_argument("--object", required=True, help="URDF, object folder (also PartNet-Mobility's and a CHAIRS "
                                                        "release's AHOI_ROOT/Meshes_wt/<id>), mesh (OBJ/PLY/STL/GLB), "
                                                        "DATASET_DIR:OBJECT_ID of a prepared dataset, or an OBJECT_ID "
                                                        "of the one dataset under datasets/ holding it")
    sample.add_argument("--state", nargs="*", action=_ListOption, metavar="NAME=VALUE", default=[],
                        help="articulation state (rad or m); unnamed joints stay at their default")
    _loading_arguments(sample)
    sample.add_argument("--interaction", help="ask for one interaction (a pose program the model knows); 'none': "
                        "the label dropped (the pose marginal); default: open, each sample's interaction drawn "
                        "from the model's p(interaction | object) where it has one")
    sample.add_argument("--n", type=_positive_int, default=defaults.n, help="samples to keep")
    sample.add_argument("--checkpoint", help="diffusion checkpoint folder (default: the shipped model)")
    _prior_arguments(sample, "interaction prior checkpoint (default: the shipped prior, where it scores the model's "
                             "body; with --no-filter: none unless given, then it scores the samples)")
    _body_argument(sample)
    sample.add_argument("--sampler", choices=list(SAMPLERS), default=defaults.sampler)
    sample.add_argument("--cfg-scale", type=_finite_float, default=defaults.cfg_scale,
                        help="classifier-free guidance scale (1: off)")
    sample.add_argument("--guidance", action=argparse.BooleanOptionalAction, default=defaults.guidance,
                        help="physics guidance (penetration + contact) while sampling (default off: the filter "
                             "keeps only plausible samples either way and unguided they stay nearer the data; with "
                             "--no-filter it raises the plausible rate from about 49 to 91 %%)")
    sample.add_argument("--guidance-scale", type=_non_negative_float, default=defaults.guidance_scale,
                        help="physics guidance strength")
    sample.add_argument("--guidance-min-alpha-cumprod", type=float, default=defaults.guidance_min_alpha_cumprod,
                        help="guide only at steps whose alphas_cumprod is at least this (0: every step; "
                             "default: the model's own, 0 if it names none)")
    _sampling_arguments(sample, defaults)
    sample.add_argument("--filter", action=argparse.BooleanOptionalAction, default=defaults.filter,
                        help="draw more candidates, drop implausible ones, keep --n of the rest (--selection)")
    _filter_selection_arguments(sample, defaults)
    sample.add_argument("--max-penetration", type=_non_negative_float, default=defaults.max_penetration,
                        help="m, filter threshold on penetration (both ways: object in body, body in object)")
    sample.add_argument("--max-contact", type=_non_negative_float, default=defaults.max_contact,
                        help="m, filter threshold on the contact value")
    sample.add_argument("--max-prior-score", type=_non_negative_float,
                        help="filter threshold on the prior score (default: rank only)")
    sample.add_argument("--refine", action="store_true", help="run penetration removal on the kept samples")
    sample.add_argument("--trajectory", action="store_true", help="log the denoising steps too (--rrd)")
    sample.add_argument("--seed", type=int, default=defaults.seed)
    sample.add_argument("--out", default="samples.npz",
                        help="output .npz (SMPL-X keys + scores + metadata; default %(default)s)")
    sample.add_argument("--rrd", help="also write a rerun recording")
    sample.add_argument("--overlay", action="store_true", help="overlay the bodies on one object (default: a grid)")
    sample.add_argument("--spawn", action="store_true", help="open the viewer when one can start")
    _screenshot_argument(sample)
    _quiet_argument(sample)
    sample.set_defaults(func=cmd_sample, file_outputs=("out", "rrd", "screenshot"))
    view = commands.add_parser("view", help="log saved samples to a rerun recording",
                               description="Log a samples .npz (from `chairs-gen sample`) to a rerun recording.")
    view.add_argument("samples", help="samples .npz")
    view.add_argument("--rrd", required=True, help="output .rrd")
    view.add_argument("--object", help="object (default: the one recorded in the samples file)")
    _loading_arguments(view, recorded=True)
    _body_argument(view)
    view.add_argument("--overlay", action="store_true")
    view.add_argument("--spawn", action="store_true")
    _screenshot_argument(view)
    view.set_defaults(func=cmd_view, file_outputs=("rrd", "screenshot"))
    dview = dsub.add_parser("view", help="log a prepared dataset's ground-truth interactions to rerun",
                            description="Log one object's ground-truth interactions (the object at each sample's "
                                        "articulation state + the body) to a rerun recording.")
    dview.add_argument("dir", help="prepared dataset folder")
    dview.add_argument("--object", help="object id (default: the split's first)")
    dview.add_argument("--split", default="train", choices=["train", "val", "test"])
    dview.add_argument("--n", type=_positive_int, default=16, help="interactions to show")
    dview.add_argument("--rrd", required=True)
    _screenshot_argument(dview)
    _body_argument(dview)
    dview.set_defaults(func=cmd_data_view, file_outputs=("rrd", "screenshot"))
    evaluate = commands.add_parser("evaluate", help="measure a diffusion model or an interaction prior on a prepared split",
                                   description="A diffusion checkpoint: sample it on every object of a split and "
                                               "report penetration, contact, plausible rate, diversity (APD), "
                                               "coverage and precision, with and without guidance and filter. An "
                                               "interaction-prior checkpoint: the AUROC of its score on the split's "
                                               "real pairs against perturbed ones.")
    evaluate.add_argument("--checkpoint", required=True, help="a diffusion or an interaction-prior checkpoint folder")
    evaluate.add_argument("--data", required=True, help="prepared dataset folder")
    evaluate.add_argument("--split", default="test", choices=["train", "val", "test"])
    evaluate.add_argument("--n", type=_positive_int, default=32, help="samples per object")
    evaluate.add_argument("--variant", nargs="*", action=_ListOption,
                          default=["plain", "guided", "filtered", "guided+filtered"],
                          choices=["plain", "guided", "filtered", "guided+filtered"])
    _prior_arguments(evaluate, "interaction prior checkpoint (the prior score of every variant; the filter ranks by it; "
                               "default: the shipped prior, where it scores the model's body)")
    _sampling_arguments(evaluate, defaults)  # for every variant
    _filter_selection_arguments(evaluate, defaults)  # for the filtered variants
    evaluate.add_argument("--seed", type=int, default=0)
    evaluate.add_argument("--plausible-negatives", action="store_true",
                          help="a prior: also score every perturbed pair like a sample and report how many still "
                               "pass the plausibility criterion, and the AUROC without them (minutes)")
    evaluate.add_argument("--json", help="write every number (per object and overall) to this JSON file")
    _quiet_argument(evaluate)
    evaluate.set_defaults(func=cmd_evaluate, file_outputs=("json",))
    comp = commands.add_parser("compare", help="compare runs on the same objects, seeds and sample counts",
                               description="Evaluate several checkpoints on the same data and write report.md "
                                           "(one table, best values marked), PNG plots and one .rrd.")
    comp.add_argument("--run", nargs="+", action=_ListOption, required=True, metavar="NAME=CHECKPOINT")
    comp.add_argument("--data", required=True)
    comp.add_argument("--split", default="test", choices=["train", "val", "test"])
    comp.add_argument("--n", type=_positive_int, default=16)
    comp.add_argument("--variant", nargs="*", action=_ListOption, default=["plain", "guided+filtered"],
                      choices=["plain", "guided", "filtered", "guided+filtered"])
    _prior_arguments(comp, "interaction prior checkpoint for every run (the prior score; the filter ranks by it; "
                           "default: the shipped prior, where it scores the first run's body)")
    _sampling_arguments(comp, defaults)  # for every variant of every run
    _filter_selection_arguments(comp, defaults)  # for the filtered variants
    comp.add_argument("--seed", type=int, default=0)
    comp.add_argument("--out", required=True, help="report folder")
    _quiet_argument(comp)
    comp.set_defaults(func=cmd_compare, folder_outputs=("out",))
    dinfo = dsub.add_parser("info", help="counts by split, family and program",
                            description="Print a prepared dataset's counts by split, family and program.")
    dinfo.add_argument("dir", help="prepared dataset folder (with manifest.json)")
    dinfo.add_argument("--json", action="store_true", help="one JSON object")
    dinfo.set_defaults(func=cmd_data_info)
    train = commands.add_parser("train", help="train the diffusion model or the interaction prior",
                                description="Train with a TOML recipe from training/. Checkpoints (safetensors + "
                                            "JSON) go to OUT/checkpoint, metrics to OUT/metrics.jsonl. For several "
                                            "processes: torchrun --nproc_per_node=N -m chairs_gen.train KIND ...")
    train.add_argument("kind", choices=["diffusion", "prior"])
    train.add_argument("--config", required=True, help="training recipe (TOML), e.g. training/diffusion.toml")
    train.add_argument("--data", help="prepared dataset folder (default: the recipe's [data] dir)")
    train.add_argument("--out", help="run folder (default: runs/<recipe name>)")
    train.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    train.add_argument("--init", metavar="CHECKPOINT",
                       help="diffusion only: start from this checkpoint's weights and tokenizer (e.g. the shipped "
                            "chairs_gen/assets/models/diffusion) with a new optimiser and schedule")
    train.add_argument("--set", nargs="*", action=_ListOption, default=[], metavar="TABLE.KEY=VALUE",
                       help="override recipe values, e.g. train.steps=200 train.batch_size=16 (repeatable)")
    _quiet_argument(train)
    train.set_defaults(func=cmd_train, folder_outputs=("out",))
    ensemble = commands.add_parser("ensemble", help="combine interaction priors trained from different seeds into one",
                                   description="Write one interaction-prior checkpoint that scores with the mean of "
                                               "its members' scores (priors trained with the same recipe and body, "
                                               "e.g. different train.seed). Use it as --prior or --checkpoint.")
    ensemble.add_argument("members", nargs="+", metavar="PRIOR", help="interaction-prior checkpoint folders (two or more)")
    ensemble.add_argument("--out", required=True, help="the ensemble's checkpoint folder")
    ensemble.set_defaults(func=cmd_ensemble, folder_outputs=("out",))
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def _check_outputs(args) -> None:
    """Fail before any work where an output cannot be written: the options each command names in
    `file_outputs` and `folder_outputs` (its `set_defaults`)."""
    from chairs_gen.files import check_output_file, check_output_folder

    for name in getattr(args, "file_outputs", ()):
        check_output_file(getattr(args, name))
    for name in getattr(args, "folder_outputs", ()):
        check_output_folder(getattr(args, name))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if getattr(args, "default_out", None) and args.out is None:  # the design's datasets/<name>/
        args.out = args.default_out(args)
    warnings.showwarning = _one_line_warning
    try:
        _check_outputs(args)
        return args.func(args)
    except ChairsGenError as exc:
        print(f"chairs-gen: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and friends
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:  # Ctrl-C: nothing half-written (every writer renames a finished file into place)
        print("chairs-gen: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
