"""Physics guidance settings, swept: the guided variant of `chairs-gen evaluate` (no filter) for
each setting, on the same objects, states and seeds.

    python benchmarks/guidance_sweep.py --data datasets/chairs-like [--checkpoint DIR] [--n 16] \\
        w_object_inside=0 w_object_inside=10 guidance_scale=300 w_contact=0 spheres_per_bone=6 ...

A setting is comma-separated KEY=VALUE: `SampleSettings` fields (guidance_scale, guidance_clip,
steps, ...), `InteractionObjective` weights (w_penetration, w_contact, w_object_inside) and the
body spheres' `spheres_per_bone` / `spheres_shrink`. An empty setting is the defaults. Prints one
table row per setting.
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = ("plausible_rate", "penetration_depth_mm", "body_penetration_mm", "contact_value_mm", "apd_m", "coverage_m")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--checkpoint", default=str(ROOT / "chairs_gen" / "assets" / "models" / "diffusion"))
    parser.add_argument("--split", default="test")
    parser.add_argument("--n", type=int, default=16)
    parser.add_argument("--json", help="write every setting's overall numbers here")
    parser.add_argument("settings", nargs="*", default=[""])
    args = parser.parse_args()

    import chairs_gen.models.guidance as guidance
    import chairs_gen.sampling as sampling
    from chairs_gen.eval.evaluate import evaluate

    defaults = sampling.SampleSettings, guidance.InteractionObjective, guidance.fit_body_spheres
    results = {}
    print("| setting | samples | " + " | ".join(COLUMNS) + " | s |")
    print("|---" * (len(COLUMNS) + 3) + "|")
    for setting in args.settings:
        values = {k: float(v) for k, v in (item.split("=", 1) for item in setting.split(",") if item)}
        objective = {k: values.pop(k) for k in list(values) if k.startswith("w_")}
        spheres = {k.removeprefix("spheres_"): values.pop(k) for k in list(values) if k.startswith("spheres_")}
        if "per_bone" in spheres:
            spheres["per_bone"] = int(spheres["per_bone"])
        if "steps" in values:
            values["steps"] = int(values["steps"])
        # the sampler builds these itself: give it the setting's defaults
        sampling.SampleSettings = functools.partial(defaults[0], **values)
        guidance.InteractionObjective = functools.partial(defaults[1], **objective)
        guidance.fit_body_spheres = functools.partial(defaults[2], **spheres)
        start = time.perf_counter()
        try:
            result = evaluate(args.checkpoint, args.data, split=args.split, n=args.n, variants=("guided",))
        finally:
            sampling.SampleSettings, guidance.InteractionObjective, guidance.fit_body_spheres = defaults
        overall = result["variants"]["guided"]["overall"]
        results[setting or "defaults"] = overall
        cells = " | ".join(f"{overall[c]:.4g}" for c in COLUMNS)
        print(f"| {setting or 'defaults'} | {overall['samples']} | {cells} | {time.perf_counter() - start:.0f} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
