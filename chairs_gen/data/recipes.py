"""Synthetic dataset recipes: `chairs-like` (many procedural objects, a third or more articulated,
split by object 70/10/20 as the CHAIRS paper), `couch-like` (4 rigid objects, three chairs and a
sofa, the same number of interactions: the contrast the paper draws with COUCH) and
`articulated-test` (articulated objects only, all for testing: the paper's experiment compares
on articulated objects, of which the chairs-like test split holds only a few).

Generation is per object: its applicable programs share the object's budget of interactions and
are solved together in mixed batches, asking each program for as many attempts as its yield so far
says it needs; after two rounds (`ROUNDS`) the best-converging programs make up what the others could not
deliver. One shard per object is written atomically, so an interrupted run resumes where it
stopped, and everything is deterministic by seed.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Collection

import numpy as np
import torch

from chairs_gen.body.model import BodyModel
from chairs_gen.data.prepared import object_entry, shard_entry, shard_path, split_by_object, write_manifest
from chairs_gen.errors import ChairsGenError
from chairs_gen.files import save_npz
from chairs_gen.interaction.synth import PROGRAMS, Synthesizer, applicable_programs
from chairs_gen.objects import load_object
from chairs_gen.objects.procedural import FAMILIES, generate_object, generate_objects, write_object

BATCH = 96  # samples per optimisation (programs mixed)
ROUNDS = 2  # tries per program before the best-converging programs take over its share


@dataclass(frozen=True)
class Recipe:
    name: str
    objects: int
    per_object: int
    description: str


RECIPES = {
    "chairs-like": Recipe("chairs-like", 60, 200, "procedural objects of every family, split by object 70/10/20"),
    "couch-like": Recipe("couch-like", 4, 3000, "4 rigid objects (three chairs and a sofa), all for training"),
    "articulated-test": Recipe("articulated-test", 16, 100, "articulated procedural objects, all for testing"),
}
# COUCH-like objects: rigid variants, found by seed (family, seed, index) so they are always the same
COUCH_LIKE = (("dining_chair", 0, 0), ("armchair", 0, 0), ("lounge_chair", 0, 1), ("sofa", 0, 0))
# articulated-test objects are drawn from this index on (the families in turn, the rigid ones
# skipped), far past the chairs-like recipe's indices 0..objects-1, so that with the same seed no
# object is one a chairs-like model trained on
HELD_OUT_INDEX = 10_000


def _objects(recipe: Recipe, count: int, seed: int) -> list[tuple[object, str]]:
    """(object, split) pairs."""
    if recipe.name == "couch-like":
        objects = [generate_object(f, s, i) for f, s, i in COUCH_LIKE[:count]]
        for obj in objects:
            if obj.num_joints:
                raise AssertionError(f"{obj.name} should be rigid")
        return [(obj, "train") for obj in objects]
    if recipe.name == "articulated-test":
        return [(obj, "test") for obj in _articulated_objects(count, seed)]
    objects = list(generate_objects(count, seed))
    split = split_by_object([obj.name for obj in objects], seed)
    return [(obj, split[obj.name]) for obj in objects]


def _articulated_objects(count: int, seed: int) -> list:
    """The first `count` articulated objects from `HELD_OUT_INDEX` on, the families in turn."""
    moving = (obj for obj in generate_objects(None, seed, sorted(FAMILIES), start=HELD_OUT_INDEX) if obj.num_joints)
    return list(itertools.islice(moving, count))


def _generate_for_object(synth: Synthesizer, obj, per_object: int, seed: int) -> dict[str, np.ndarray]:
    """`per_object` valid interactions shared by the object's applicable programs, solved in mixed
    batches (one optimisation serves many programs); what a hard program cannot deliver in
    `ROUNDS` tries goes to the programs that converge best."""
    programs = applicable_programs(obj)
    if per_object < len(programs):  # fewer interactions than programs: a seeded choice of programs
        chosen = np.random.default_rng(seed).choice(len(programs), per_object, replace=False)
        programs = [programs[i] for i in sorted(chosen)]
    shares = np.full(len(programs), per_object // len(programs))
    shares[: per_object - shares.sum()] += 1
    wanted = {p.name: int(k) for p, k in zip(programs, shares)}
    by_name = {p.name: p for p in programs}
    tried = dict.fromkeys(wanted, 0)
    got = dict.fromkeys(wanted, 0)
    kept = {k: [] for k in ("transl", "global_orient", "body_pose", "betas", "joint_values", "program")}
    calls = 0
    for round_ in range(ROUNDS + 1):
        if round_ == ROUNDS:  # the rest goes to the programs with the best yields so far
            missing = sum(max(0, wanted[n] - got[n]) for n in wanted)
            best = sorted(wanted, key=lambda n: -got[n] / max(tried[n], 1))[:3]
            for name in wanted:
                wanted[name] = got[name]
            for i in range(missing):
                wanted[best[i % len(best)]] += 1
        batch = []
        for name in wanted:
            need = wanted[name] - got[name]
            if need > 0:  # ask for more than needed by the yield seen so far
                rate = got[name] / tried[name] if tried[name] else 0.7
                # no cap per round: a large per-object budget (couch-like's 3,000) needs several
                # batches of one program, which the chunking below runs BATCH at a time
                batch += [by_name[name]] * (int(need / max(rate, 0.35)) + 2)
        if not batch:
            break
        for start in range(0, len(batch), BATCH):
            chunk = batch[start:start + BATCH]
            result = synth.generate(obj, chunk, seed=int(seed * 1_000_003 + calls))
            calls += 1
            for name in dict.fromkeys(result.programs):
                rows = [i for i, n in enumerate(result.programs) if n == name]
                tried[name] += len(rows)
                valid = [i for i in rows if bool(result.valid[i])][: max(0, wanted[name] - got[name])]
                if not valid:
                    continue
                aa = result.params.map(lambda t: t[valid]).axis_angle()
                for key in ("transl", "global_orient", "body_pose", "betas"):
                    kept[key].append(aa[key])
                kept["joint_values"].append(result.states[valid].numpy().astype(np.float32))
                kept["program"].append(np.array([name] * len(valid)))
                got[name] += len(valid)
    if not kept["transl"]:
        raise ChairsGenError(f"{obj.name}: no valid interaction could be generated")
    return {k: np.concatenate(v) for k, v in kept.items()}


def _write_shard(synth: Synthesizer, object_dir: Path, shard: Path, per_object: int, seed: int) -> None:
    loaded = load_object(object_dir)  # generate on the object as users will load it
    save_npz(shard, **_generate_for_object(synth, loaded, per_object, seed))


_WORKER_SYNTH: Synthesizer | None = None


def _start_worker(body: BodyModel, seed: int, threads: int) -> None:
    global _WORKER_SYNTH
    torch.set_num_threads(threads)
    _WORKER_SYNTH = Synthesizer(body, seed=seed)


def _worker_shard(object_dir: Path, shard: Path, per_object: int, seed: int) -> None:
    _write_shard(_WORKER_SYNTH, object_dir, shard, per_object, seed)


def synthesize_dataset(recipe_name: str, out: str | os.PathLike, body: BodyModel, *, objects: int | None = None,
                       per_object: int | None = None, seed: int = 0, workers: int = 1,
                       splits: Collection[str] | None = None,
                       progress: Callable[[str], None] | None = None) -> dict:
    """Write (or resume) a prepared synthetic dataset; returns its manifest.

    `splits` (default: all) limits the run to those splits' objects: each object's shard is seeded
    by its place in the whole recipe, so it is the one a full build writes, and a later run (another
    split, or none) completes the dataset around it (the test split alone is all `evaluate` reads, a
    fifth of the chairs-like work). The manifest lists every object of the recipe whose shard is in
    `out`, so that one split's run does not drop an earlier run's split from it.

    With `workers` > 1, objects are generated in that many processes that split the torch threads
    between them (one each on 2 cores): the engine's many small tensor ops use a second thread
    poorly (1.2x on the 2-core development VM), a second process better (1.3x there). Results are
    deterministic by seed for a given number of workers and threads.
    """
    if recipe_name not in RECIPES:
        raise ChairsGenError(f"unknown recipe {recipe_name!r}; recipes: {', '.join(RECIPES)}")
    recipe = RECIPES[recipe_name]
    count = recipe.objects if objects is None else objects
    if count <= 0 or (per_object is not None and per_object <= 0) or workers <= 0:
        raise ChairsGenError("--objects, --per-object and --workers must be positive")
    if recipe.name == "couch-like" and count > len(COUCH_LIKE):
        raise ChairsGenError(f"couch-like has {len(COUCH_LIKE)} objects")
    per_object = recipe.per_object if per_object is None else per_object
    out = Path(out)
    start = time.perf_counter()
    pairs = _objects(recipe, count, seed)
    present = {split for _, split in pairs}
    unknown = sorted(set(splits or ()) - present)
    if unknown:
        raise ChairsGenError(f"{recipe.name} has no {', '.join(unknown)} split; "
                             f"its splits: {', '.join(sorted(present))}")
    wanted = [index for index, (_, split) in enumerate(pairs) if splits is None or split in splits]
    todo = []  # (object name, object folder, shard, seed) of the shards still to write
    for index in wanted:
        obj = pairs[index][0]
        object_dir = out / "objects" / obj.name
        if not (object_dir / "object.urdf").exists():
            write_object(obj, out / "objects")
        shard = shard_path(out, obj.name)
        if shard.exists():  # completed shards are kept: the run resumes after them
            if progress:
                progress(obj.name)
        else:
            todo.append((obj.name, object_dir, shard, seed + index))
    if workers == 1 or len(todo) <= 1:
        synth = Synthesizer(body, seed=seed)
        for name, object_dir, shard, object_seed in todo:
            _write_shard(synth, object_dir, shard, per_object, object_seed)
            if progress:
                progress(name)
    else:
        threads = max(1, torch.get_num_threads() // workers)
        context = multiprocessing.get_context("spawn")  # no fork of a process whose torch threads run
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=context, initializer=_start_worker,
                                 initargs=(body, seed, threads)) as pool:
            futures = {pool.submit(_worker_shard, object_dir, shard, per_object, object_seed): name
                       for name, object_dir, shard, object_seed in todo}
            for future in as_completed(futures):
                future.result()  # a worker's error stops the run; completed shards stay
                if progress:
                    progress(futures[future])
    entries, shards = [], []
    for obj, split in pairs:  # this run's objects, all written now, and any earlier run's
        shard = shard_path(out, obj.name)
        if not shard.exists():
            continue
        with np.load(shard, allow_pickle=False) as data:
            programs, n = sorted(set(data["program"].tolist())), len(data["transl"])
        entries.append(object_entry(obj, split, programs))
        shards.append(shard_entry(obj.name, split, n))
    provenance = {"families": sorted(FAMILIES), "programs": sorted(PROGRAMS), "machine": platform.machine(),
                  "workers": workers, "seconds": round(time.perf_counter() - start, 1)}
    return write_manifest(out, recipe.name, entries, shards, body=body.name, seed=seed, provenance=provenance,
                          per_object=per_object)
