"""Body / interaction benchmark: prints a table of median timings on this machine.

    python benchmarks/interaction.py [--repeats 5]

Targets (2-core CPU): all interaction measures for 32 bodies against one 7-part object under
300 ms; voxels of one body at 64^3 under 20 ms.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

from timing import timed  # benchmarks/timing.py (the script's folder is on sys.path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(min(2, os.cpu_count() or 1))
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from conftest import sitting_params  # the tests' seated pose

    from chairs_gen.body import load_body_model
    from chairs_gen.body.voxels import voxelize
    from chairs_gen.interaction import remove_penetration, score_interactions
    from chairs_gen.interaction.measures import object_in_body_depth
    from chairs_gen.objects.procedural import generate_object

    body = load_body_model()
    chair = generate_object("recliner", seed=0, index=1)  # 7 parts
    chair.sdf_grids
    params = sitting_params(body, chair, batch=32, forward=0.05)
    params.transl[:, 2] -= torch.linspace(0.01, 0.04, 32)  # from 1 to 4 cm into the seat
    state = chair.default_state
    with torch.no_grad():
        out = body(params)
        clear = params.map(lambda t: t.clone())
        clear.transl[:, 2] = params.transl[:, 2].max() + 0.03  # 32 bodies just above the seat
        out_clear = body(clear)
    surface = chair.surface_points(state, 2048, seed=0).points
    dense = chair.surface_points(state, 30000, seed=0)
    rows = [
        ("body forward (LBS), 32 bodies x 13,718 vertices", timed(lambda: body(params), args.repeats)),
        ("all measures, 32 bodies vs 7-part object, all penetrating",
         timed(lambda: score_interactions(out.vertices, body.faces, chair, state, surface), args.repeats)),
        ("  of which CHAIRS penetration depth (object points in bodies)",
         timed(lambda: object_in_body_depth(surface.expand(32, -1, -1), out.vertices, body.faces), args.repeats)),
        ("all measures, 32 bodies vs 7-part object, none penetrating",
         timed(lambda: score_interactions(out_clear.vertices, body.faces, chair, state, surface), args.repeats)),
        ("voxels, 1 body, 64^3", timed(lambda: voxelize(out.vertices[:1], body.faces, out.joints[:1, 0],
                                                          params.global_orient[:1], resolutions=(64,)), args.repeats)),
        ("voxels, 1 body + object, 64/32/16/8",
         timed(lambda: voxelize(out.vertices[:1], body.faces, out.joints[:1, 0], params.global_orient[:1], dense),
               args.repeats)),
        ("penetration removal, 1 body (200 steps)",
         timed(lambda: remove_penetration(params[31:32], body, chair, state), max(1, args.repeats // 2))),
    ]
    print(f"body: {body.name} ({body.num_vertices} vertices); object: {chair.name} ({len(chair.parts)} parts); "
          f"torch threads: {torch.get_num_threads()}")
    print(f"| {'measurement':<62} | {'median ms':>9} |")
    print(f"|{'-' * 64}|{'-' * 11}|")
    for name, ms in rows:
        print(f"| {name:<62} | {ms:>9.1f} |")


if __name__ == "__main__":
    main()
