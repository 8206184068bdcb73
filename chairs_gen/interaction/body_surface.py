"""Depth of points inside K posed body meshes of one topology, with NVIDIA Warp's BVH.

Why Warp: a body's faces never change, only its vertices, so each batch slot keeps one BVH that is
built once and *refit* when the vertices move (~0.6 ms for a 27k-face body on this machine), where
point-cloud-utils or embree rebuild their structure on every call (15-30 ms per body). Inside-ness is
the mesh's generalized winding number (Warp's fast winding number, Barill et al. 2018, refit with the
BVH) above 1/2, so a point inside two overlapping limbs (seated thighs into the belly) is inside,
where a closest-point pseudo-normal sign is wrong. (Counting crossings along one ray, as this did
before, is exact only if no crossing is missed; Warp's ray query misses some where a ray passes
through overlapping limbs, and such points, centimetres from any surface, came out inside.) Warp runs
its kernels on the CPU here and on CUDA when the vertices are CUDA tensors; kernels compile once into
Warp's kernel cache.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os

import torch

# the fast winding number's accuracy (Warp's default): clusters of faces farther than this many times
# their size are taken as their dipole; at 2 it equals point-cloud-utils' winding numbers on every
# point checked near seated bodies (at 0.5 a fifth of them were wrong)
WINDING_ACCURACY = 2.0


@functools.cache
def _warp():
    """(warp module, kernel), imported on first use: `import warp` costs ~0.6 s."""
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no banner or "module compiled" lines in the CLI's output

    @wp.kernel
    def depth_inside_kernel(meshes: wp.array(dtype=wp.uint64), points: wp.array2d(dtype=wp.vec3),
                            low: wp.array(dtype=wp.vec3), high: wp.array(dtype=wp.vec3),
                            accuracy: float, out: wp.array2d(dtype=float)):
        body, i = wp.tid()
        p = points[body, i]
        lo = low[body]
        hi = high[body]
        out[body, i] = 0.0
        # outside the body's bounding box a point is outside the body: no query needed
        if p[0] < lo[0] or p[1] < lo[1] or p[2] < lo[2] or p[0] > hi[0] or p[1] > hi[1] or p[2] > hi[2]:
            return
        # the closest point on the surface, and the sign from the winding number (< 0: inside)
        query = wp.mesh_query_point_sign_winding_number(meshes[body], p, wp.length(hi - lo), accuracy, 0.5)
        if query.result and query.sign < 0.0:
            out[body, i] = wp.length(wp.mesh_eval_position(meshes[body], query.face, query.u, query.v) - p)

    if torch.cuda.is_available():
        wp.init()
    else:  # Warp's native init prints a "no CUDA driver" line to fd 2 on a machine without a GPU
        with _stderr_silenced():
            wp.init()
    return wp, depth_inside_kernel


@contextlib.contextmanager
def _stderr_silenced():
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


class BodySurfaces:
    """One refittable BVH per batch slot for bodies sharing `faces` (F, 3) on `device`."""

    def __init__(self, faces: torch.Tensor, device: torch.device):
        wp, _ = _warp()
        self.device = wp.device_from_torch(device)
        self.indices = wp.array(faces.to(torch.int32).reshape(-1).cpu().numpy(), dtype=int, device=self.device)
        self.meshes: list = []

    def _refit(self, vertices: torch.Tensor) -> None:
        wp, _ = _warp()
        for slot, body in enumerate(vertices):
            points = wp.from_torch(body.contiguous(), dtype=wp.vec3)
            if slot == len(self.meshes):
                self.meshes.append(wp.Mesh(points=wp.clone(points), indices=self.indices,
                                           support_winding_number=True))
            else:
                self.meshes[slot].points.assign(points)
                self.meshes[slot].refit()

    def depth_inside(self, vertices: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """(K, N) depth of points (K, N, 3) inside bodies (K, V, 3): distance to the surface, 0 outside.

        Inside means a winding number above 1/2, so a point inside two overlapping limbs is inside.
        Not differentiable.
        """
        wp, kernel = _warp()
        vertices = vertices.detach().to(torch.float32)
        points = points.detach().to(device=vertices.device, dtype=torch.float32).contiguous()
        self._refit(vertices)
        low, high = vertices.amin(1).contiguous(), vertices.amax(1).contiguous()
        out = torch.empty(points.shape[:2], dtype=torch.float32, device=vertices.device)
        ids = wp.array([m.id for m in self.meshes[:len(vertices)]], dtype=wp.uint64, device=self.device)
        wp.launch(kernel, dim=points.shape[:2], device=self.device,
                  inputs=[ids, wp.from_torch(points, dtype=wp.vec3), wp.from_torch(low, dtype=wp.vec3),
                          wp.from_torch(high, dtype=wp.vec3), WINDING_ACCURACY, wp.from_torch(out)])
        wp.synchronize_device(self.device)
        return out


_POOL: dict[tuple[str, str], BodySurfaces] = {}


def body_surfaces(faces: torch.Tensor, device: torch.device) -> BodySurfaces:
    """The shared `BodySurfaces` for this topology and device (its BVHs are reused across calls)."""
    key = (hashlib.blake2b(faces.to(torch.int64).cpu().numpy().tobytes(), digest_size=16).hexdigest(), str(device))
    if key not in _POOL:
        if len(_POOL) >= 8:  # a few topologies at most (open body, SMPL-X, test meshes)
            _POOL.pop(next(iter(_POOL)))
        _POOL[key] = BodySurfaces(faces, torch.device(device))
    return _POOL[key]
