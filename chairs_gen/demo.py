"""`chairs-gen demo`: the shipped models on a few procedural objects, articulated ones at two
states each, filtered, logged to one recording, summarised in a table. No data or model files
are needed beyond the package (the open body is built on first use)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

# candidates drawn per kept sample: half of `sample`'s default (12), which keeps the demo well
# under two minutes on 2 CPU cores (74 s at 12, 44-50 s at 6, docs/results.md 2026-12-21 17:58)
DEMO_OVERSAMPLE = 6.0
# (family, index, [states]): rigid chairs once, articulated ones at two states
DEMO_OBJECTS = (
    ("dining_chair", 0, [{}]),
    ("office_chair", 2, [{}, {"seat_lift": 0.05, "back_recline": 0.35}]),
    ("recliner", 0, [{}, {"back_recline": 0.5}]),
    ("sofa", 0, [{}]),
    ("stool", 5, [{}, {"seat_lift": 0.025, "seat_swivel": 1.0}]),
)


def run_demo(out: str | os.PathLike = "demo.rrd", n: int = 4, seed: int = 0,
             progress=None) -> tuple[list[dict], float]:
    """(one summary row per object and state, seconds): the shipped models, filtered."""
    import rerun as rr

    from chairs_gen.objects.procedural import generate_object
    from chairs_gen.sampling import SampleSettings, drop_reasons, dropped_mask, load_sampling_models, sample_interactions
    from chairs_gen.viz.recording import recording
    from chairs_gen.viz.samples import log_samples, samples_blueprint

    models = load_sampling_models()
    body = models.body
    rows = []
    started = time.perf_counter()
    with recording(out, samples_blueprint(True, root="demo")) as rec:
        row = 0
        for family, index, states in DEMO_OBJECTS:
            obj = generate_object(family, seed=0, index=index)
            for values in states:
                state = obj.state({k: v for k, v in values.items() if k in obj.joint_names})
                if progress:
                    progress(f"{obj.name} {values or 'default state'}")
                # the defaults `sample` runs, with fewer candidates
                settings = SampleSettings(n=n, seed=seed + row, oversample=DEMO_OVERSAMPLE)
                samples = sample_interactions(models.model, body, obj, state, settings, num_points=models.num_points,
                                              prior=models.prior)
                log_samples(rec, obj, state, body, samples.params, samples.scores, root=f"demo/{row}",
                            origin=(0.0, 3.0 * row, 0.0), title=f"{obj.name} {values or ''}", table=False,
                            labels=samples.report["interactions"])
                scores = samples.scores
                # the filter's own thresholds, counted again on what was kept (it may keep the best
                # failures when nothing passes)
                plausible = ~dropped_mask(drop_reasons(scores, settings), len(scores["penetration_depth"]))
                rows.append({"object": obj.name, "state": ", ".join(f"{k}={v:g}" for k, v in values.items()) or "default",
                             "drawn": samples.report["drawn"], "kept": samples.report["kept"],
                             "plausible": f"{int(plausible.sum())}/{len(plausible)}",
                             "penetration_mm": float(np.mean(scores["penetration_depth"]) * 1000),
                             "contact_mm": float(np.mean(scores["contact_value"]) * 1000)})
                row += 1
        # the blueprint's text view shows one document: the summary, a row per object and state
        rec.log("score_table", rr.TextDocument("## demo\n\n" + summary_table(rows), media_type=rr.MediaType.MARKDOWN),
                static=True)
    return rows, round(time.perf_counter() - started, 1)


def summary_table(rows: list[dict]) -> str:
    lines = [f"| {'object':<20} | {'state':<34} | drawn | kept | plausible | penetration mm | contact mm |",
             f"|{'-' * 22}|{'-' * 36}|-------|------|-----------|----------------|------------|"]
    for r in rows:
        lines.append(f"| {r['object']:<20} | {r['state']:<34} | {r['drawn']:>5} | {r['kept']:>4} | {r['plausible']:>9} | "
                     f"{r['penetration_mm']:>14.1f} | {r['contact_mm']:>10.1f} |")
    return "\n".join(lines)


def print_summary(rows: list[dict], seconds: float, out: Path) -> None:
    print(summary_table(rows))
    print(f"wrote {out} in {seconds} s; open it with: rerun {out}")
