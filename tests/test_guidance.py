"""The physics guidance objective against known placements of a body over a stool."""

from __future__ import annotations

import pytest
import torch

from chairs_gen.body.frames import NATIVE_TO_CANONICAL
from chairs_gen.body.params import BodyParams
from chairs_gen.body.tokens import BodyTokenizer
from chairs_gen.models.diffusion import DDPMSampler, PhysicsGuidance, linear_schedule
from chairs_gen.models.guidance import InteractionObjective
from chairs_gen.objects.procedural import generate_object


@pytest.fixture(scope="module")
def setup(open_body):
    stool = generate_object("stool", seed=0, index=5)
    tokenizer = BodyTokenizer()  # identity statistics: tokens are the raw values
    return stool, tokenizer


def standing_at(open_body, height: float) -> BodyParams:
    """An upright T-pose body whose lowest vertex is `height` above the floor, over the seat."""
    params = BodyParams.identity(1)
    params.global_orient[:] = NATIVE_TO_CANONICAL
    with torch.no_grad():
        low = open_body(params).vertices[0, :, 2].min()
    params.transl[:, 2] = height - low
    return params


def test_contact_is_the_gap_and_penetration_zero_above_the_object(open_body, setup):
    stool, tokenizer = setup
    top = stool.bounds()[1, 2]
    params = standing_at(open_body, float(top) + 0.10)  # feet 10 cm above the stool's highest point
    objective = InteractionObjective(open_body, tokenizer, stool, stool.default_state[None])
    terms = objective.terms(tokenizer.encode(params))
    penetration, contact = terms["penetration"], terms["contact"]
    assert float(penetration) == 0.0 and float(terms["object_inside"]) == 0.0
    # the soft minimum is within a few temperatures (1 cm) of the true minimum, 10 cm
    assert 0.06 < float(contact) < 0.105


def test_the_gradient_pushes_a_sunk_body_out(open_body, setup):
    stool, tokenizer = setup
    sunk = standing_at(open_body, stool.seat_height() - 0.25)  # legs through the seat
    x = tokenizer.encode(sunk)
    objective = InteractionObjective(open_body, tokenizer, stool, stool.default_state[None], w_contact=0.0)
    before = objective(x)
    assert float(before) > 0.0
    guidance = PhysicsGuidance(objective, scale=1.0, clip=1.0)
    grad = guidance.gradient(x)
    assert grad.abs().sum() > 0 and torch.isfinite(grad).all()
    # a descent direction: a small step along it lowers the objective (the objective is not smooth
    # at the scale of centimetres: a 5 cm step can overshoot the thin seat, depending on the
    # seat's surface samples)
    after = objective(x - 0.005 * grad / grad.norm())
    assert float(after) < float(before)


def test_guided_sampling_lowers_penetration(open_body, setup):
    """A model that keeps whatever it is given (its x0 estimate is x_t), started at a sunk body:
    unguided it stays sunk; guided, every step's mean moves out of the object."""
    stool, tokenizer = setup
    sunk = tokenizer.encode(standing_at(open_body, stool.seat_height() - 0.45))  # hips in the seat
    schedule = linear_schedule(steps=20, beta_start=1e-4, beta_end=1e-3)

    def keep(x_t, t, condition):
        abar = schedule.alphas_cumprod[t].reshape(-1, 1, 1)
        return (x_t - abar.sqrt() * x_t) / (1 - abar).sqrt()

    objective = InteractionObjective(open_body, tokenizer, stool, stool.default_state[None], w_contact=0.0)
    start = sunk.expand(2, -1, -1).clone()

    def run(guidance):
        return DDPMSampler(schedule).sample(keep, start.shape, None, noise=start, guidance=guidance,
                                            generator=torch.Generator().manual_seed(1)).x0

    plain, guided = run(None), run(PhysicsGuidance(objective, scale=2e4, clip=0.1))
    assert (objective(plain) > 1e-2).all()
    assert (objective(guided) < 0.5 * objective(plain)).all()


def test_a_thin_seat_through_the_thighs_is_seen_by_the_body_spheres(open_body):
    """A lounge chair's 2.5 cm seat slab through a seated body's thighs: few body vertices are
    inside it (the body-side term hardly sees it), its points are inside the body's spheres, and
    descending the objective lifts the body."""
    from conftest import posed_category_meshes, sitting_params

    chair = generate_object("lounge_chair", seed=0, index=39)
    (seat,) = posed_category_meshes(chair, chair.default_state, "chair_seat")
    low, high = seat.bounds[:, 2]
    assert high - low < 0.03  # the thin seat this test is about
    seated = sitting_params(open_body, chair)
    with torch.no_grad():
        joints = open_body(seated).joints[0]
    thigh = (joints[[1, 2]] + joints[[4, 5]]).mean(0) / 2  # the middle of both thigh bones
    seated.transl[:, 2] -= float(thigh[2]) - 0.01 - (low + high) / 2  # thigh axes 1 cm above the slab's middle
    tokenizer = BodyTokenizer()
    x = tokenizer.encode(seated)
    state = chair.default_state[None]
    objective = InteractionObjective(open_body, tokenizer, chair, state, w_contact=0.0)
    blind = InteractionObjective(open_body, tokenizer, chair, state, w_contact=0.0, w_object_inside=0.0)
    terms = objective.terms(x)
    assert float(terms["object_inside"]) > 1.0  # metres, summed over the slab's points in the thighs
    assert float(terms["penetration"]) < 0.2 * float(terms["object_inside"])
    up = seated.map(lambda t: t.clone())
    up.transl[:, 2] += 0.01
    lift = tokenizer.encode(up) - x  # the token direction of lifting the body by 1 cm
    gradient = lambda o: PhysicsGuidance(o, scale=1.0, clip=1e9).gradient(x)
    assert float((gradient(objective) * lift).sum()) < 0  # descending the objective lifts the body
    assert float((gradient(objective) * lift).sum()) < 5 * float((gradient(blind) * lift).sum())


def test_body_spheres_lie_inside_the_body(open_body):
    """Points inside the spheres are inside the mesh (winding number), at rest and seated."""
    from conftest import sitting_params
    from chairs_gen.body.spheres import fit_body_spheres
    from chairs_gen.interaction.body_surface import body_surfaces

    spheres = fit_body_spheres(open_body)
    assert (spheres.radii > 0.02).float().mean() > 0.7  # most bones carry real volume
    g = torch.Generator().manual_seed(0)
    chair = generate_object("armchair", seed=0, index=0)
    for params in (BodyParams.identity(1), sitting_params(open_body, chair)):
        with torch.no_grad():
            out = open_body(params)
        centres, radii = spheres.centres(out.joints)[0], spheres.radii.flatten()
        keep = radii > 0
        direction = torch.nn.functional.normalize(torch.randn(keep.sum(), 20, 3, generator=g), dim=-1)
        inner = centres[keep, None] + direction * radii[keep, None, None] * torch.rand(keep.sum(), 20, 1, generator=g)
        inside = body_surfaces(open_body.faces, "cpu").depth_inside(out.vertices, inner.reshape(1, -1, 3)) > 0
        assert float(inside.float().mean()) > 0.99


def test_sphere_depth_is_the_deepest_sphere_and_its_gradient():
    """Two spheres on one bone, points at known places: the depth is the largest `radius - distance`
    (0 outside), and its gradient moves the joints along the point-to-centre direction."""
    from chairs_gen.body.spheres import BodySpheres, sphere_depth

    spheres = BodySpheres(torch.tensor([[0, 1]]), torch.tensor([0.25, 0.75]), torch.tensor([[0.2, 0.1]]))
    joints = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], requires_grad=True)  # centres x = 0.25, 0.75
    points = torch.tensor([[[0.25, 0.05, 0.0], [0.75, 0.0, 0.08], [0.5, 0.5, 0.0]]])
    depth = sphere_depth(points, joints, spheres)
    # 0.2 - 0.05 in the first sphere; 0.1 - 0.08 in the second; the third is outside both
    assert torch.allclose(depth, torch.tensor([[0.15, 0.02, 0.0]]), atol=1e-5)
    (gradient,) = torch.autograd.grad(depth[0, 0], joints)
    # depth = r - |p - c|, c = 0.75 j0 + 0.25 j1: d/dc = (p - c) / |p - c| = +y, shared 3:1 by the joints
    assert torch.allclose(gradient[0], torch.tensor([[0.0, 0.75, 0.0], [0.0, 0.25, 0.0]]), atol=1e-4)
