"""Training pairs for the interaction prior: human occupancy at several resolutions, the real
object's occupancy and a perturbed object's occupancy, all in the body's pelvis/heading cube.

Per sample of a `PreparedDataset` split: the body is posed (full mesh) and voxelised at every
resolution; the object surface at the sample's articulation state is voxelised at the top
resolution; and a perturbed copy O' of the same object, revoxelised in the same body frame, is the
contrastive negative. The perturbation (deterministic per (index, seed)):

- always a horizontal translation of 10-30 cm in a uniformly random direction (so the seat moves
  out from under the pelvis: the body floats, sinks into a part, or sits on an edge);
- with probability 1/2 also a yaw of 20-60 degrees (random sign) about the vertical through the
  seat centre (the canonical origin, which stays under the seat at every state);
- with probability 1/2 (articulated objects) also a fresh articulation state, uniform within the
  limits.

The paper perturbs the object's rotation and location by Gaussian noise (0.1 rad, 0.2 m); bounded
ranges keep every negative clearly off (a tiny perturbation is a plausible pair, not a negative).

Voxelising costs tens of ms per pair at 64^3, so `precompute(path)` writes every pair once as bit
arrays (`np.packbits`) in a compressed `.npz` (no pickle, written atomically) and serves from it.

Cached pairs are fixed: each has one negative. In training, `augment_pairs` adds what a cache
cannot (the prior otherwise learns its few dozen training objects and their negatives by heart):

- a mirror image of the whole pair across the body's sagittal plane (the grid's Y axis; exact at
  every resolution, the cube being centred on the pelvis): a mirrored person on a mirrored chair
  is as plausible as the original;
- fresh negatives: the real object's grid moved by a new random displacement from the same
  ranges (yaw about the grid's vertical axis, then the horizontal translation), resampled at the
  voxel centres. Unlike the cached negatives these rotate about the pelvis, not the seat centre,
  and keep the articulation state.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from chairs_gen.body.model import BodyModel
from chairs_gen.body.params import BodyParams
from chairs_gen.body.voxels import CUBE_SIZE, surface_occupancy, voxelize
from chairs_gen.data.prepared import PreparedDataset
from chairs_gen.errors import ChairsGenError
from chairs_gen.files import atomic_path, load_npz
from chairs_gen.geometry import rotation_z, transform_points, transform_vectors

CACHE_VERSION = 1


@dataclass(frozen=True)
class Perturbation:
    """How the negative object O' is displaced (see the module docstring)."""

    translation: tuple[float, float] = (0.10, 0.30)  # metres, horizontal, always applied
    yaw_degrees: tuple[float, float] = (20.0, 60.0)  # about the vertical through the seat
    yaw_probability: float = 0.5
    state_probability: float = 0.5  # a new uniform articulation state (articulated objects only)

    def draw_displacements(self, batch: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """(yaw (B,) radians, shift (B, 2) metres) of `batch` fresh negatives (no state change)."""
        u = torch.rand(batch, 5, generator=generator, dtype=torch.float64)
        low, high = self.translation
        distance = low + (high - low) * u[:, 0]
        direction = 2 * math.pi * u[:, 1]
        shift = torch.stack([distance * torch.cos(direction), distance * torch.sin(direction)], -1)
        low, high = (math.radians(a) for a in self.yaw_degrees)
        yaw = (low + (high - low) * u[:, 2]) * torch.where(u[:, 3] < 0.5, -1.0, 1.0) * (u[:, 4] < self.yaw_probability)
        return yaw.float(), shift.float()


class VoxelPairs(Dataset):
    """(human, object, perturbed object) occupancy grids for each sample of `dataset`.

    Items: `object` and `perturbed` (1, R, R, R) float at the top resolution, `human` a tuple of
    (1, r, r, r) float per resolution (top first), `object_id`, `index`.
    """

    def __init__(self, dataset: PreparedDataset, body: BodyModel, resolutions=(32, 16, 8, 4), *, seed: int = 0,
                 object_points: int = 30000, perturbation: Perturbation = Perturbation()):
        self.dataset, self.body = dataset, body
        self.resolutions = tuple(int(r) for r in resolutions)
        self.seed, self.object_points, self.perturbation = seed, object_points, perturbation
        self.cache: dict[str, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.dataset)

    # ------------------------------------------------------------------ perturbations
    def perturbation_of(self, index: int, obj) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(object_T_perturbed (4, 4), new articulation state or None) for sample `index`."""
        p = self.perturbation
        rng = np.random.default_rng([self.seed, index])
        direction = rng.uniform(0, 2 * math.pi)
        distance = rng.uniform(*p.translation)
        yaw = 0.0
        if rng.random() < p.yaw_probability:
            yaw = math.radians(rng.uniform(*p.yaw_degrees)) * rng.choice([-1.0, 1.0])
        state = None
        change_state = rng.random() < p.state_probability  # drawn always, so the stream does not depend on the object
        state_seed = int(rng.integers(2 ** 62))
        if change_state and obj.num_joints:
            state = obj.random_states(1, torch.Generator().manual_seed(state_seed))[0]
        transform = rotation_z(torch.tensor(float(yaw), dtype=obj.dtype)).clone()
        transform[:2, 3] = torch.tensor([math.cos(direction), math.sin(direction)], dtype=obj.dtype) * float(distance)
        return transform, state

    # ------------------------------------------------------------------ voxelising
    def compute(self, indices) -> dict[str, np.ndarray]:
        """Occupancy (bool) of a batch of samples: `object`/`perturbed` (B, R, R, R), `human_<r>`
        (B, r, r, r), and `object_id` (B,)."""
        samples = [self.dataset[i] for i in indices]
        params = BodyParams(**{k: torch.stack([s["body"][k] for s in samples]) for k in samples[0]["body"]})
        real_points, real_normals, fake_points, fake_normals = [], [], [], []
        for index, sample in zip(indices, samples):
            obj = self.dataset.object(sample["object_id"])
            state = sample["joint_values"][:obj.num_joints]
            real = obj.surface_points(state, self.object_points, seed=0)
            transform, new_state = self.perturbation_of(index, obj)
            moved = real if new_state is None else obj.surface_points(new_state, self.object_points, seed=0)
            real_points.append(real.points[0])
            real_normals.append(real.normals[0])
            fake_points.append(transform_points(transform, moved.points[0]))
            fake_normals.append(transform_vectors(transform, moved.normals[0]))
        with torch.no_grad():
            out = self.body(params)
        grids = voxelize(out.vertices, self.body.faces, out.joints[:, 0], params.global_orient,
                         resolutions=self.resolutions)
        top = self.resolutions[0]
        result = {f"human_{r}": grids.body[r].numpy() for r in self.resolutions}
        result["object"] = surface_occupancy(torch.stack(real_points), torch.stack(real_normals), grids.frame, top).numpy()
        result["perturbed"] = surface_occupancy(torch.stack(fake_points), torch.stack(fake_normals), grids.frame, top).numpy()
        result["object_id"] = np.array([s["object_id"] for s in samples])
        return result

    def __getitem__(self, index: int) -> dict:
        if self.cache is not None:
            def grid(key, r):
                bits = np.unpackbits(self.cache[key][index], count=r ** 3)
                return torch.from_numpy(bits.reshape(1, r, r, r).astype(np.float32))
            object_id = str(self.cache["object_id"][index])
        else:
            grids = self.compute([index])

            def grid(key, r):
                return torch.from_numpy(grids[key][0][None].astype(np.float32))
            object_id = str(grids["object_id"][0])
        top = self.resolutions[0]
        return {"object": grid("object", top), "human": tuple(grid(f"human_{r}", r) for r in self.resolutions),
                "perturbed": grid("perturbed", top), "object_id": object_id, "index": index}

    # ------------------------------------------------------------------ cache
    def cache_key(self) -> dict:
        """What the cached grids depend on; a cache with another key is rebuilt."""
        shards = [s for s in self.dataset.manifest["shards"] if s["split"] == self.dataset.split]
        return {"version": CACHE_VERSION, "dataset": str(self.dataset.directory.resolve()), "split": self.dataset.split,
                "shards": shards, "body": self.body.name, "resolutions": list(self.resolutions),
                "seed": self.seed, "object_points": self.object_points, "perturbation": asdict(self.perturbation)}

    def precompute(self, cache_path: str | os.PathLike, batch_size: int = 16, progress: bool = False) -> "VoxelPairs":
        """Voxelise every pair once into `cache_path` (or load it if it matches) and serve from it;
        `progress` shows a bar (thousands of pairs take minutes)."""
        from tqdm import tqdm

        if len(self) == 0:
            raise ChairsGenError(f"{self.dataset.directory}: the {self.dataset.split} split has no samples to voxelise")
        cache_path = Path(cache_path)
        key = json.dumps(self.cache_key(), sort_keys=True)
        if cache_path.is_file():
            data = load_npz(cache_path)
            if str(data["key"]) == key:
                self.cache = data
                return self
        packed: dict[str, list[np.ndarray]] = {}
        bar = tqdm(total=len(self), desc=f"voxel pairs ({self.dataset.split})", unit="pair", disable=not progress)
        for start in range(0, len(self), batch_size):
            grids = self.compute(list(range(start, min(start + batch_size, len(self)))))
            bar.update(len(grids["object_id"]))
            for name, value in grids.items():
                if name != "object_id":  # (B, R, R, R) bool -> (B, R^3 / 8) uint8
                    value = np.packbits(value.reshape(len(value), -1), axis=1)
                packed.setdefault(name, []).append(value)
        bar.close()
        arrays = {name: np.concatenate(parts) for name, parts in packed.items()}
        arrays["key"] = np.array(key)
        with atomic_path(cache_path) as tmp:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, **arrays)
        self.cache = arrays
        return self


# ---------------------------------------------------------------------- training augmentation
def displace_occupancy(grids: torch.Tensor, yaw: torch.Tensor, shift: torch.Tensor, size: float = CUBE_SIZE) -> torch.Tensor:
    """Occupancy grids (B, 1, R, R, R) in (x, y, z) index order, their content turned by `yaw` (B,)
    about the grid's vertical axis and then moved by `shift` (B, 2) metres horizontally, resampled
    at the voxel centres (nearest voxel); what comes in from outside the cube is empty."""
    cos, sin, zero, one = torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw), torch.ones_like(yaw)
    inverse_rotation = torch.stack([torch.stack([cos, sin, zero], -1), torch.stack([-sin, cos, zero], -1),
                                    torch.stack([zero, zero, one], -1)], -2)  # R^T: output q reads R^T (q - t)
    t = torch.cat([shift, zero[:, None]], -1) / (size / 2)  # affine_grid's units: half the cube
    theta = torch.cat([inverse_rotation, -(inverse_rotation @ t[..., None])], -1)
    # affine_grid orders coordinates (W, H, D), i.e. (z, y, x) for our (B, 1, X, Y, Z) grids
    order = [2, 1, 0]
    theta = theta[:, order][:, :, order + [3]].to(grids.dtype)
    sampling = F.affine_grid(theta, list(grids.shape), align_corners=False)
    return F.grid_sample(grids, sampling, mode="nearest", padding_mode="zeros", align_corners=False)


def augmentation_draws(batch: int, generator: torch.Generator, mirror: bool, fresh_negatives: float,
                       perturbation: Perturbation = Perturbation()) -> dict[str, torch.Tensor]:
    """A training step's random choices per pair: `mirror` (B,) and `fresh` (B,) bool (with
    probability 1/2 and `fresh_negatives`), and each fresh negative's `yaw` (B,) and `shift` (B, 2)."""
    u = torch.rand(batch, 2, generator=generator)
    yaw, shift = perturbation.draw_displacements(batch, generator)
    return {"mirror": (u[:, 0] < 0.5) & mirror, "fresh": u[:, 1] < fresh_negatives, "yaw": yaw, "shift": shift}


def augment_pairs(objects: torch.Tensor, perturbed: torch.Tensor, human: list[torch.Tensor],
                  draws: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, list[torch.Tensor]]:
    """A batch of pairs with `augmentation_draws` applied: fresh negatives where `fresh`, then
    every grid of the pairs where `mirror` mirrored across the body's sagittal plane (y -> -y)."""
    fresh = draws["fresh"].view(-1, 1, 1, 1, 1)
    if fresh.any():
        perturbed = torch.where(fresh, displace_occupancy(objects, draws["yaw"], draws["shift"]), perturbed)
    mirror = draws["mirror"].view(-1, 1, 1, 1, 1)
    if mirror.any():
        flip = lambda grid: torch.where(mirror, grid.flip(-2), grid)
        objects, perturbed, human = flip(objects), flip(perturbed), [flip(h) for h in human]
    return objects, perturbed, human
