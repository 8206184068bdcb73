"""Synthetic interaction throughput: valid interactions per second, per program, on this machine.

    python benchmarks/synth.py [--batch 64] [--mixed]

`--mixed` instead times what the dataset recipes run: batches of 96 attempts mixing all of an
object's applicable programs, on four objects (recliner, dining chair, office chair, sofa).

Target (2-core CPU): >= 20 valid interactions per second.
"""

from __future__ import annotations

import argparse
import os
import time

import torch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--mixed", action="store_true", help="mixed-program batches of 96, as the recipes run")
    args = parser.parse_args()
    torch.set_num_threads(min(2, os.cpu_count() or 1))

    from chairs_gen.body import load_body_model
    from chairs_gen.interaction.synth import PROGRAMS, Synthesizer
    from chairs_gen.objects.procedural import generate_object

    synth = Synthesizer(load_body_model())
    if args.mixed:
        return mixed(synth)
    cases = [("dining_chair", 0, "sit_upright"), ("office_chair", 2, "lean_back"), ("dining_chair", 0, "perch_front"),
             ("armchair", 1, "arms_on_armrests"), ("stool", 5, "hands_on_seat"), ("office_chair", 2, "lean_forward"),
             ("recliner", 0, "feet_on_footrest"), ("dining_chair", 0, "cross_legs"), ("office_chair", 2, "twist_talk_behind"),
             ("office_chair", 2, "head_on_headrest"), ("stool", 5, "sit_sideways"), ("dining_chair", 0, "stretch"),
             ("dining_chair", 0, "reach_floor"), ("dining_chair", 0, "stand_beside")]
    print(f"batch {args.batch}; torch threads: {torch.get_num_threads()}")
    print(f"| {'object':<18} | {'program':<18} | {'valid':>7} | {'seconds':>7} | {'valid / s':>9} |")
    print(f"|{'-' * 20}|{'-' * 20}|{'-' * 9}|{'-' * 9}|{'-' * 11}|")
    total_valid, total_time = 0, 0.0
    for family, index, name in cases:
        obj = generate_object(family, seed=0, index=index)
        obj.sdf_grids  # built once (cached); not part of the throughput
        start = time.perf_counter()
        result = synth.generate(obj, PROGRAMS[name], args.batch, seed=0)
        seconds = time.perf_counter() - start
        valid = int(result.valid.sum())
        total_valid, total_time = total_valid + valid, total_time + seconds
        print(f"| {obj.name:<18} | {name:<18} | {valid:>3}/{args.batch:<3} | {seconds:>7.1f} | {valid / seconds:>9.1f} |")
    print(f"| {'all':<18} | {'':<18} | {total_valid:>7} | {total_time:>7.1f} | {total_valid / total_time:>9.1f} |")



def mixed(synth) -> None:
    from chairs_gen.interaction.synth import PROGRAMS, applicable
    from chairs_gen.interaction.synth.engine import seat_width
    from chairs_gen.objects.procedural import generate_object

    print(f"mixed batches of 96; torch threads: {torch.get_num_threads()}")
    print(f"| {'object':<18} | {'programs':>8} | {'valid':>7} | {'seconds':>7} | {'valid / s':>9} |")
    print(f"|{'-' * 20}|{'-' * 10}|{'-' * 9}|{'-' * 9}|{'-' * 11}|")
    total_valid, total_time = 0, 0.0
    for family, index in (("recliner", 3), ("dining_chair", 0), ("office_chair", 2), ("sofa", 0)):
        obj = generate_object(family, seed=0, index=index)
        obj.sdf_grids
        programs = [p for p in PROGRAMS.values() if applicable(p, set(obj.part_categories), seat_width(obj))]
        batch = (programs * 96)[:96]
        synth.generate(obj, batch[:4], seed=1)  # warm-up
        start = time.perf_counter()
        result = synth.generate(obj, batch, seed=0)
        seconds = time.perf_counter() - start
        valid = int(result.valid.sum())
        total_valid, total_time = total_valid + valid, total_time + seconds
        print(f"| {obj.name:<18} | {len(programs):>8} | {valid:>3}/96  | {seconds:>7.1f} | {valid / seconds:>9.1f} |")
    print(f"| {'all':<18} | {'':>8} | {total_valid:>7} | {total_time:>7.1f} | {total_valid / total_time:>9.1f} |")


if __name__ == "__main__":
    main()
