"""Synthetic interaction throughput: valid interactions per second, per program, on this machine.

    python benchmarks/synth.py [--batch 64] [--mixed [--workers 2]]

`--mixed` instead times what the dataset recipes run: batches of 96 attempts mixing all of an
object's applicable programs, on four objects (recliner, dining chair, office chair, sofa).
With `--workers W`, W processes (splitting the torch threads, as `data synth --workers`) run that
at the same time, each with its own seed, and the table adds up their valid interactions over the
wall time of the slowest: the machine's throughput.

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
    parser.add_argument("--workers", type=int, default=1, help="with --mixed: processes running at once")
    args = parser.parse_args()
    if args.mixed and args.workers > 1:
        return parallel_mixed(args.workers)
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
             ("dining_chair", 0, "reach_floor"), ("dining_chair", 0, "stand_beside"), ("bench", 3, "lie_on_sofa")]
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



MIXED_OBJECTS = (("recliner", 3), ("dining_chair", 0), ("office_chair", 2), ("sofa", 0))


def prepare_mixed(synth, seed: int = 0) -> list:
    """(object, its applicable programs) for `MIXED_OBJECTS`: SDF grids built, the engine warmed up."""
    from chairs_gen.interaction.synth import applicable_programs
    from chairs_gen.objects.procedural import generate_object

    prepared = []
    for family, index in MIXED_OBJECTS:
        obj = generate_object(family, seed=0, index=index)
        obj.sdf_grids
        programs = applicable_programs(obj)
        synth.generate(obj, programs[:4], seed=seed + 1)
        prepared.append((obj, programs))
    return prepared


def time_mixed(synth, prepared, seed: int = 0):
    """(object name, programs, valid, seconds) per object: one timed mixed batch of 96 each."""
    for obj, programs in prepared:
        start = time.perf_counter()
        result = synth.generate(obj, (programs * 96)[:96], seed=seed)
        yield obj.name, len(programs), int(result.valid.sum()), time.perf_counter() - start


def mixed(synth) -> None:
    print(f"mixed batches of 96; torch threads: {torch.get_num_threads()}")
    print(f"| {'object':<18} | {'programs':>8} | {'valid':>7} | {'seconds':>7} | {'valid / s':>9} |")
    print(f"|{'-' * 20}|{'-' * 10}|{'-' * 9}|{'-' * 9}|{'-' * 11}|")
    total_valid, total_time = 0, 0.0
    for name, programs, valid, seconds in time_mixed(synth, prepare_mixed(synth)):
        total_valid, total_time = total_valid + valid, total_time + seconds
        print(f"| {name:<18} | {programs:>8} | {valid:>3}/96  | {seconds:>7.1f} | {valid / seconds:>9.1f} |")
    print(f"| {'all':<18} | {'':>8} | {total_valid:>7} | {total_time:>7.1f} | {total_valid / total_time:>9.1f} |")


def _mixed_worker(seed: int, threads: int, ready, results) -> None:
    torch.set_num_threads(threads)
    from chairs_gen.body import load_body_model
    from chairs_gen.interaction.synth import Synthesizer

    synth = Synthesizer(load_body_model())
    prepared = prepare_mixed(synth, seed)
    ready.wait()  # all workers start timing together
    start = time.perf_counter()
    valid = sum(row[2] for row in time_mixed(synth, prepared, seed))
    results.put((seed, valid, time.perf_counter() - start))


def parallel_mixed(workers: int) -> None:
    import multiprocessing

    threads = max(1, torch.get_num_threads() // workers)  # as `data synth --workers` splits them
    context = multiprocessing.get_context("spawn")
    ready, results = context.Barrier(workers), context.Queue()
    processes = [context.Process(target=_mixed_worker, args=(seed, threads, ready, results))
                 for seed in range(workers)]
    for process in processes:
        process.start()
    rows = sorted(results.get() for _ in processes)
    for process in processes:
        process.join()
    wall = max(seconds for _, _, seconds in rows)
    total = sum(valid for _, valid, _ in rows)
    print(f"mixed batches of 96 on {len(MIXED_OBJECTS)} objects, {workers} processes x {threads} torch threads")
    print(f"| {'worker (seed)':<14} | {'valid':>7} | {'seconds':>7} |")
    print(f"|{'-' * 16}|{'-' * 9}|{'-' * 9}|")
    for seed, valid, seconds in rows:
        print(f"| {seed:<14} | {valid:>3}/{96 * len(MIXED_OBJECTS):<3} | {seconds:>7.1f} |")
    print(f"| {'all':<14} | {total:>7} | {wall:>7.1f} |  {total / wall:.1f} valid/s")


if __name__ == "__main__":
    main()
