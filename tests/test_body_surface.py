"""Depth of points inside posed bodies (Warp BVH, fast winding number) against independent facts:
analytic spheres (including two overlapping ones, a self-intersecting mesh) and point-cloud-utils'
winding numbers and closest points on seated bodies."""

import numpy as np
import point_cloud_utils as pcu
import torch
import trimesh

from chairs_gen.interaction.body_surface import body_surfaces
from chairs_gen.objects.procedural import generate_object
from conftest import sitting_params


def sphere(radius: float, centre=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    mesh.apply_translation(centre)
    return mesh


def test_depth_inside_overlapping_spheres_is_analytic():
    # one mesh made of two spheres that overlap: points in the lens are inside both (winding 2)
    a, b = sphere(0.3, (-0.15, 0, 0)), sphere(0.3, (0.15, 0, 0))
    vertices = torch.tensor(np.concatenate([a.vertices, b.vertices]), dtype=torch.float32)
    faces = torch.tensor(np.concatenate([a.faces, b.faces + len(a.vertices)]))
    points = torch.rand(1, 5000, 3, generator=torch.Generator().manual_seed(0)) * 1.0 - 0.5
    depth = body_surfaces(faces, torch.device("cpu")).depth_inside(vertices[None], points)[0]
    to_a = (points[0] - torch.tensor([-0.15, 0, 0])).norm(dim=1)
    to_b = (points[0] - torch.tensor([0.15, 0, 0])).norm(dim=1)
    inside = (to_a < 0.3) | (to_b < 0.3)
    # depth = distance to the nearest of the two spheres' surfaces (an icosphere is within 0.2 mm)
    expected = torch.minimum((0.3 - to_a).abs(), (0.3 - to_b).abs()) * inside
    clear = ((to_a - 0.3).abs() > 1e-3) & ((to_b - 0.3).abs() > 1e-3)  # off the faceted surface
    assert inside[clear].sum() > 500 and ((to_a < 0.3) & (to_b < 0.3)).sum() > 100
    assert torch.equal(depth[clear] > 0, inside[clear])
    torch.testing.assert_close(depth[clear], expected[clear], atol=5e-4, rtol=0)


def test_depth_inside_a_seated_body_matches_point_cloud_utils(open_body):
    chair = generate_object("dining_chair", seed=1)
    params = sitting_params(open_body, chair, batch=3, forward=0.05)
    params.transl[:, 2] -= torch.tensor([0.0, 0.02, 0.04])
    vertices = open_body(params).vertices
    generator = torch.Generator().manual_seed(1)
    near = torch.randint(0, vertices.shape[1], (3000,), generator=generator)
    points = vertices[:, near] + 0.03 * torch.randn(3, 3000, 3, generator=generator)
    surfaces = body_surfaces(open_body.faces, torch.device("cpu"))
    depth = surfaces.depth_inside(vertices, points)
    faces = open_body.faces.numpy()
    for k in range(3):
        v, p = vertices[k].double().numpy(), points[k].double().numpy()
        inside = pcu.triangle_soup_fast_winding_number(v, faces, p) > 0.5
        distance, _, _ = pcu.closest_points_on_mesh(p, v, faces)
        assert inside.sum() > 500  # seated thighs overlap the belly: these count too
        # every point off the surface classified as point-cloud-utils does (a count of crossings
        # along one ray, used before, missed a crossing and put one point 4.6 mm outside inside)
        off_surface = distance > 5e-4
        assert off_surface.mean() > 0.95
        np.testing.assert_array_equal(depth[k].numpy()[off_surface] > 0, inside[off_surface])
        both = inside & (depth[k].numpy() > 0)
        np.testing.assert_allclose(depth[k].numpy()[both], distance[both], atol=1e-5)
    # the BVHs are refit, not rebuilt: a smaller batch after a larger one reuses the first slots
    again = surfaces.depth_inside(vertices[2:], points[2:])
    torch.testing.assert_close(again[0], depth[2])
