import math

import numpy as np
import torch

from chairs_gen.geometry import heading_angle, invert_rigid, remove_heading, rotation_z, transform_points
from conftest import axis_rotation, homogeneous


def random_rigid(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        rotation = axis_rotation(rng.normal(size=3), rng.uniform(-math.pi, math.pi))
        out.append(homogeneous(rotation, rng.normal(size=3)))
    return torch.tensor(np.stack(out))


def test_invert_rigid_matches_general_inverse():
    t = random_rigid(16)
    assert torch.allclose(invert_rigid(t), torch.linalg.inv(t), atol=1e-12)


def test_transform_points_matches_homogeneous_product():
    t = random_rigid(4, seed=1)
    p = torch.randn(4, 10, 3, dtype=torch.float64)
    homog = torch.cat([p, torch.ones(4, 10, 1, dtype=torch.float64)], -1)
    expected = (t @ homog.transpose(-1, -2)).transpose(-1, -2)[..., :3]
    assert torch.allclose(transform_points(t, p), expected, atol=1e-12)


def test_remove_heading_keeps_only_the_tilt():
    # R = Rz(psi) Ry(phi): the heading is psi and what stays is Ry(phi)
    for psi, phi in [(0.7, 0.2), (-2.5, -0.3), (3.0, 0.0)]:
        r = homogeneous(axis_rotation([0, 0, 1], psi) @ axis_rotation([0, 1, 0], phi), [1, 2, 3])
        t = torch.tensor(r)
        assert math.isclose(float(heading_angle(t)), psi, abs_tol=1e-9)
        assert torch.allclose(remove_heading(t), torch.tensor(homogeneous(axis_rotation([0, 1, 0], phi))), atol=1e-9)


def test_rotation_z_is_a_right_handed_turn():
    x_axis = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)
    turned = transform_points(rotation_z(torch.tensor(math.pi / 2, dtype=torch.float64)), x_axis)
    assert torch.allclose(turned, torch.tensor([[0.0, 1.0, 0.0]], dtype=torch.float64), atol=1e-12)


def test_matrix_to_axis_angle_is_the_minimal_representation():
    from chairs_gen.geometry import axis_angle_to_matrix, matrix_to_axis_angle

    aa = torch.tensor([[-1.9, 0.1, 0.05], [-2.5, 0.0, 0.0], [1.7, 0.2, 0.0], [0.0, 3.0, 0.0]], dtype=torch.float64)
    back = matrix_to_axis_angle(axis_angle_to_matrix(aa))
    torch.testing.assert_close(back, aa, atol=1e-9, rtol=0)


def test_nearest_rotation_is_the_chordal_mean_of_rotations():
    from chairs_gen.geometry.rotations import nearest_rotation

    base = random_rigid(3, seed=2)[:, :3, :3].clone()
    torch.testing.assert_close(nearest_rotation(base), base, atol=1e-9, rtol=0)  # a rotation is its own nearest
    # the mean of base @ Rx(+a) and base @ Rx(-a) is base, by symmetry, for any a below pi / 2
    for angle in (0.3, 1.2):
        turn = torch.tensor(axis_rotation([1, 0, 0], angle))
        pair_sum = base @ turn + base @ turn.T
        torch.testing.assert_close(nearest_rotation(pair_sum), base, atol=1e-9, rtol=0)
    # a reflection and a noisy matrix come back as proper rotations
    noisy = base + 0.05 * torch.randn(3, 3, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    reflected = base * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64)
    for matrix in (noisy, reflected):
        rotation = nearest_rotation(matrix)
        torch.testing.assert_close(rotation @ rotation.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(3, 3, 3),
                                   atol=1e-9, rtol=0)
        torch.testing.assert_close(torch.det(rotation), torch.ones(3, dtype=torch.float64), atol=1e-9, rtol=0)
    assert (nearest_rotation(noisy) - base).norm(dim=(-1, -2)).max() < 0.1
