"""The synthetic interaction engine: realism of its poses, measured on the posed skeleton."""

import pytest
import torch

from chairs_gen.errors import ChairsGenError
from chairs_gen.geometry import matrix_to_axis_angle
from chairs_gen.interaction.synth import PROGRAMS, Synthesizer
from chairs_gen.interaction.synth.anatomy import BODY_LOWER, BODY_UPPER
from chairs_gen.interaction.synth.engine import back_lean, clip_per_sample, seat_footprint
from chairs_gen.objects.procedural import generate_object

J = {"pelvis": 0, "left_hip": 1, "right_hip": 2, "left_knee": 4, "right_knee": 5, "left_ankle": 7,
     "right_ankle": 8, "neck": 12}


def angle(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    cos = (u * v).sum(-1) / (u.norm(dim=-1) * v.norm(dim=-1))
    return torch.rad2deg(torch.acos(cos.clamp(-1, 1)))


def hip_and_knee_flexion(joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Anatomical flexion from joint positions: hip = thigh vs the trunk's downward direction
    (0 standing), knee = 180 - the angle between thigh and shin at the knee (0 straight)."""
    trunk_down = joints[:, J["pelvis"]] - joints[:, J["neck"]]
    hips, knees = [], []
    for side in ("left", "right"):
        hip, knee, ankle = joints[:, J[f"{side}_hip"]], joints[:, J[f"{side}_knee"]], joints[:, J[f"{side}_ankle"]]
        hips.append(angle(knee - hip, trunk_down))
        knees.append(180 - angle(hip - knee, ankle - knee))
    return torch.stack(hips, 1), torch.stack(knees, 1)


@pytest.fixture(scope="module")
def synth(open_body):
    return Synthesizer(open_body)


def test_sit_upright_is_anatomically_plausible(synth, open_body):
    chair = generate_object("dining_chair", seed=0)
    result = synth.generate(chair, PROGRAMS["sit_upright"], 16, seed=1)
    assert result.valid.float().mean() >= 0.6  # 11/16 at this seed (docs/results.md has the yields)
    params = result.params.map(lambda t: t[result.valid])
    joints = open_body(params).joints
    hip, knee = hip_and_knee_flexion(joints)
    assert ((hip > 60) & (hip < 120)).all(), hip
    assert ((knee > 60) & (knee < 130)).all(), knee
    footprint = seat_footprint(chair, result.states[result.valid])
    pelvis = joints[:, 0, :2]
    assert ((pelvis >= footprint[:, 0, :2]) & (pelvis <= footprint[:, 1, :2])).all()
    # no joint beyond its anatomical limit
    aa = matrix_to_axis_angle(params.body_pose.double()).float()
    assert ((aa >= BODY_LOWER - 1e-4) & (aa <= BODY_UPPER + 1e-4)).all()
    # and the result is deterministic by seed
    again = synth.generate(chair, PROGRAMS["sit_upright"], 16, seed=1)
    torch.testing.assert_close(again.params.transl, result.params.transl)


def test_leaning_back_follows_the_recline(synth, open_body):
    chair = generate_object("office_chair", seed=0, index=2)
    result = synth.generate(chair, PROGRAMS["lean_back"], 16, seed=2)
    assert result.valid.float().mean() >= 0.5
    valid = result.valid
    joints = open_body(result.params.map(lambda t: t[valid])).joints
    trunk = joints[:, J["neck"]] - joints[:, J["pelvis"]]
    torso_lean = torch.rad2deg(torch.atan2(-trunk[:, 0], trunk[:, 2]))  # backwards from vertical
    backrest = torch.rad2deg(back_lean(chair, result.states[valid]))
    assert (torso_lean - backrest).abs().max() < 10, (torso_lean, backrest)
    # the states span the recline range, and the torso follows it
    assert backrest.max() - backrest.min() > 10


def test_programs_check_applicability(synth):
    stool = generate_object("stool", seed=0)
    with pytest.raises(ChairsGenError, match="needs parts chair_arm_left"):
        synth.generate(stool, PROGRAMS["arms_on_armrests"], 2, seed=0)


def test_validity_rejects_what_it_should(synth, open_body):
    chair = generate_object("armchair", seed=0)
    result = synth.generate(chair, PROGRAMS["arms_on_armrests"], 16, seed=3)
    # every kept sample has its forearms within 2 cm of the armrests and < 2 cm penetration
    assert (result.contact_distance[result.valid] < 0.02).all()
    assert (result.penetration[result.valid] < 0.02).all()
    assert result.valid.any()


PROGRAM_OBJECTS = {
    "sit_upright": ("dining_chair", 0), "lean_back": ("office_chair", 2), "lean_forward": ("office_chair", 2),
    "perch_front": ("dining_chair", 0), "hands_on_seat": ("stool", 5), "arms_on_armrests": ("armchair", 1),
    "feet_on_footrest": ("recliner", 0), "cross_legs": ("dining_chair", 0), "twist_talk_behind": ("office_chair", 2),
    "head_on_headrest": ("office_chair", 2), "sit_sideways": ("stool", 5), "stretch": ("dining_chair", 0),
    "reach_floor": ("dining_chair", 0), "stand_beside": ("dining_chair", 0), "lie_on_sofa": ("bench", 3),
}


def test_lying_needs_a_long_seat(synth):
    from chairs_gen.interaction.synth.engine import seat_width

    short, long = generate_object("bench", seed=0, index=2), generate_object("bench", seed=0, index=3)
    assert seat_width(short) < 1.6 <= seat_width(long)
    with pytest.raises(ChairsGenError, match="needs a seat at least 1.6 m wide"):
        synth.generate(short, PROGRAMS["lie_on_sofa"], 2)
    result = synth.generate(long, PROGRAMS["lie_on_sofa"], 8, seed=5)
    assert result.valid.any()
    # lying: the pelvis-to-neck line is within 30 degrees of horizontal, along the seat (canonical Y)

    joints = synth.body(result.params.map(lambda t: t[result.valid])).joints
    trunk = joints[:, 12] - joints[:, 0]
    assert (trunk[:, 2].abs() < trunk.norm(dim=-1) * 0.5).all()
    assert (trunk[:, 1].abs() > trunk[:, 0].abs()).all()


def test_there_are_at_least_fourteen_programs():
    assert len(PROGRAMS) >= 14 and set(PROGRAM_OBJECTS) <= set(PROGRAMS)


@pytest.mark.parametrize("name", sorted(PROGRAM_OBJECTS))
def test_every_program_produces_valid_interactions(synth, open_body, name):
    family, index = PROGRAM_OBJECTS[name]
    obj = generate_object(family, seed=0, index=index)
    result = synth.generate(obj, PROGRAMS[name], 12, seed=5)
    assert result.valid.any(), (name, result.penetration, result.contact_distance)
    valid = result.valid
    assert (result.penetration[valid] < 0.02).all() and (result.contact_distance[valid] < 0.02).all()
    out = open_body(result.params.map(lambda t: t[valid]))
    assert (out.vertices[..., 2] > -0.02).all()  # nobody sinks through the floor
    if PROGRAMS[name].standing:
        assert (out.joints[:, 0, 2] > obj.seat_height() + 0.2).all()  # standing: the pelvis far above the seat
    else:
        footprint = seat_footprint(obj, result.states[valid])
        assert ((out.joints[:, 0, :2] >= footprint[:, 0, :2]) & (out.joints[:, 0, :2] <= footprint[:, 1, :2])).all()


def test_the_pose_responds_to_the_seat_height(synth, open_body):
    # an office chair at its lowest and highest seat: on the low seat the knees rise above the hips
    # (feet on the floor), on the high one the thighs level out, or the feet leave the floor
    chair = generate_object("office_chair", seed=0, index=2)
    lift = chair.joint_index("seat_lift")
    knee_above_pelvis, feet_height = {}, {}
    for end in ("lower", "upper"):
        states = chair.default_state.expand(12, -1).clone()
        states[:, lift] = getattr(chair.movable_joints[lift], end)
        result = synth.solve(chair, PROGRAMS["sit_upright"], states, torch.Generator().manual_seed(4))
        valid = result.params.map(lambda t: t[result.valid])
        out = open_body(valid)
        knee_above_pelvis[end] = (out.joints[:, [J["left_knee"], J["right_knee"]], 2] - out.joints[:, [J["pelvis"]], 2]).mean()
        feet_height[end] = out.vertices[:, open_body.vertex_groups["feet"], 2].amin(1).mean()
    travel = chair.movable_joints[lift].upper - chair.movable_joints[lift].lower
    assert knee_above_pelvis["upper"] < knee_above_pelvis["lower"] - 0.3 * travel or feet_height["upper"] > feet_height["lower"] + 0.5 * travel
    # a bar stool: the feet rest on the foot ring (or dangle), not on the floor
    stool = generate_object("bar_stool", seed=0, index=6)
    ring_height = stool.metadata["dimensions"]["foot_ring_height"]
    result = synth.generate(stool, PROGRAMS["sit_upright"], 12, seed=4)
    out = open_body(result.params.map(lambda t: t[result.valid]))
    assert result.valid.any()
    lowest_foot = out.vertices[:, open_body.vertex_groups["feet"], 2].amin(1)
    assert (lowest_foot > 0.5 * ring_height).all(), (lowest_foot, ring_height)


def test_clip_per_sample_bounds_each_samples_gradient_and_keeps_its_direction():
    g = torch.Generator().manual_seed(0)
    params = [torch.zeros(5, 3, requires_grad=True), torch.zeros(5, 21, 3, requires_grad=True)]
    grads = [torch.randn(5, 3, generator=g), torch.randn(5, 21, 3, generator=g)]
    grads[0][2] *= 1000  # one sample with a spike, as a first step into the seat gives
    grads[1][2] *= 1000
    for p, grad in zip(params, grads):
        p.grad = grad.clone()
    norms = (grads[0].square().sum(1) + grads[1].square().sum((1, 2))).sqrt()
    max_norm = float(norms.sort().values[2])  # two samples above, two below, one at it
    clip_per_sample(params, max_norm)
    after = (params[0].grad.square().sum(1) + params[1].grad.square().sum((1, 2))).sqrt()
    torch.testing.assert_close(after, norms.clamp(max=max_norm))
    for p, grad in zip(params, grads):  # every sample's gradient is only scaled
        scale = (after / norms).reshape(-1, *[1] * (grad.ndim - 1))
        torch.testing.assert_close(p.grad, grad * scale)
