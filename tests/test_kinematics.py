"""Forward kinematics and the floor-anchored placement against hand-computed transforms."""

import math

import numpy as np
import pytest
import torch

from chairs_gen.objects import load_object
from chairs_gen.objects.procedural import generate_object
from conftest import axis_rotation, homogeneous, rpy_matrix, write_urdf

CHAIN = """
<link name="base"><visual><origin xyz="0 0 -0.3"/><geometry><box size="0.4 0.4 0.1"/></geometry></visual></link>
<link name="arm"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
<link name="tip"><visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual></link>
<joint name="turn" type="revolute">
  <parent link="base"/><child link="arm"/>
  <origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/><axis xyz="0 0 1"/>
  <limit lower="-2" upper="2" effort="1" velocity="1"/>
</joint>
<joint name="slide" type="prismatic">
  <parent link="arm"/><child link="tip"/>
  <origin xyz="0.5 0 0" rpy="0 0.4 0"/><axis xyz="1 0 0"/>
  <limit lower="0" upper="0.3" effort="1" velocity="1"/>
</joint>
"""


def hand_fk(q_turn, q_slide):
    """root_T_tip written out: origin1 * Rz(q) * origin2 * Tx(d)."""
    o1 = homogeneous(rpy_matrix(0.1, 0.2, 0.3), [0.1, 0.2, 0.3])
    turn = homogeneous(axis_rotation([0, 0, 1], q_turn))
    o2 = homogeneous(rpy_matrix(0, 0.4, 0), [0.5, 0, 0])
    slide = homogeneous(translation=[q_slide, 0, 0])
    return o1 @ turn @ o2 @ slide


def test_fk_of_a_known_chain_matches_hand_computation(tmp_path):
    obj = load_object(write_urdf(tmp_path / "chain.urdf", CHAIN))
    assert obj.joint_names == ["turn", "slide"]
    for q in [(0.0, 0.0), (0.7, 0.1), (-1.3, 0.25)]:
        t = obj.part_transforms(torch.tensor(q)).double()[0]
        base, tip = t[0].numpy(), t[2].numpy()
        np.testing.assert_allclose(np.linalg.inv(base) @ tip, hand_fk(*q), atol=1e-5)


def test_fk_is_differentiable_in_joint_values(tmp_path):
    obj = load_object(write_urdf(tmp_path / "chain.urdf", CHAIN))
    q = torch.tensor([[0.4, 0.1]], requires_grad=True)
    tip = obj.part_transforms(q)[0, 2, :3, 3]
    tip.sum().backward()
    eps = 1e-3
    for j in range(2):
        dq = torch.zeros(1, 2)
        dq[0, j] = eps
        with torch.no_grad():
            fd = (obj.part_transforms(q + dq)[0, 2, :3, 3].sum() - obj.part_transforms(q - dq)[0, 2, :3, 3].sum()) / (2 * eps)
        assert math.isclose(float(q.grad[0, j]), float(fd), rel_tol=2e-2, abs_tol=1e-3)


def test_revolute_sweep_moves_the_back_exactly_about_its_axis():
    obj = generate_object("office_chair", seed=3)
    i = obj.joint_index("back_recline")
    joint = obj.movable_joints[i]
    back = obj.part_names.index("chair_back")
    seat = obj.part_names.index("chair_seat")
    rest = obj.part_transforms(obj.default_state)[0].double()
    for angle in np.linspace(0, joint.upper, 5):
        state = obj.default_state.clone()
        state[i] = float(angle)
        posed = obj.part_transforms(state)[0].double()
        # the seat does not move; the back turns by `angle` about the joint axis through the pivot
        torch.testing.assert_close(posed[seat], rest[seat], atol=1e-5, rtol=0)
        pivot_frame = rest[seat].numpy() @ joint.origin  # joint frame in the world at value 0
        axis_world = pivot_frame[:3, :3] @ joint.axis
        expected = homogeneous(translation=pivot_frame[:3, 3]) @ homogeneous(axis_rotation(axis_world, angle)) \
            @ homogeneous(translation=-pivot_frame[:3, 3]) @ rest[back].numpy()
        np.testing.assert_allclose(posed[back].numpy(), expected, atol=1e-5)
        # recline tips the back backwards: its top moves towards -X
        if angle > 0:
            top_rest = rest[back].numpy() @ [0, 0, 0.5, 1]
            top_now = posed[back].numpy() @ [0, 0, 0.5, 1]
            assert top_now[0] < top_rest[0]


def test_lift_raises_the_seat_and_keeps_the_base_on_the_floor():
    obj = generate_object("office_chair", seed=1)
    i = obj.joint_index("seat_lift")
    low, high = obj.movable_joints[i].lower, obj.movable_joints[i].upper
    base = obj.part_names.index("chair_base")
    h0 = obj.seat_height()
    rest = obj.part_transforms(obj.default_state)[0]
    for value in (low, 0.0, high):
        state = obj.state({"seat_lift": value})
        assert math.isclose(obj.seat_height(state), h0 + value, abs_tol=1e-4)
        torch.testing.assert_close(obj.part_transforms(state)[0, base], rest[base], atol=1e-5, rtol=0)
        assert abs(obj.bounds(state)[0, 2]) < 1e-4  # still standing on the floor
    # all states at once (the seat part's own ray intersector) gives the same heights
    values = torch.linspace(low, high, 5)
    states = torch.stack([obj.state({"seat_lift": float(v)}) for v in values])
    torch.testing.assert_close(obj.seat_heights(states), h0 + values.to(torch.float32), atol=1e-4, rtol=0)


def test_swivel_turns_the_base_under_a_seat_that_keeps_facing_x():
    obj = generate_object("office_chair", seed=1)
    seat, base = obj.part_names.index("chair_seat"), obj.part_names.index("chair_base")
    rest = obj.part_transforms(obj.default_state)[0].double()
    turned = obj.part_transforms(obj.state({"seat_swivel": 1.0}))[0].double()
    torch.testing.assert_close(turned[seat], rest[seat], atol=1e-5, rtol=0)
    relative = (torch.linalg.inv(rest[base]) @ turned[base]).numpy()
    # the base turned by the swivel angle about the vertical axis through the seat centre
    np.testing.assert_allclose(relative[:3, :3], axis_rotation([0, 0, 1], 1.0), atol=1e-5)
    np.testing.assert_allclose(relative[:2, 3], [0, 0], atol=1e-5)


def test_rocking_tilts_the_seat_and_the_rockers_stay_on_the_floor():
    obj = generate_object("rocking_chair", seed=2)
    seat = obj.part_names.index("chair_seat")
    for angle in (-0.1, 0.1, 0.2):
        t = obj.part_transforms(obj.state({"rock": angle}))[0, seat].double().numpy()
        # positive rock = backwards: the seat's +X axis points up by `angle`
        assert math.isclose(math.asin(t[2, 0]), angle, abs_tol=1e-4)
        assert abs(obj.bounds(obj.state({"rock": angle}))[0, 2]) < 2e-3


@pytest.mark.parametrize("family", ["office_chair", "recliner", "sofa", "stool", "bar_stool", "lounge_chair",
                                    "rocking_chair", "armchair"])
def test_objects_stand_on_the_floor_at_random_states(family):
    for seed in range(3):
        obj = generate_object(family, seed)
        states = obj.random_states(6, torch.Generator().manual_seed(seed))
        for state in states:
            assert abs(obj.bounds(state)[0, 2]) < 2e-3, (obj.name, obj.state_dict(state))


def test_out_of_limit_values_are_clamped_with_a_warning():
    obj = generate_object("office_chair", seed=1)
    i = obj.joint_index("back_recline")
    with pytest.warns(UserWarning, match="clamped"):
        state = obj.state({"back_recline": 5.0})
    assert float(state[i]) == pytest.approx(float(obj.upper[i]))
    wrapped = obj.state({"seat_swivel": 3 * math.pi / 2})
    assert float(wrapped[obj.joint_index("seat_swivel")]) == pytest.approx(-math.pi / 2, abs=1e-5)


def test_unknown_joint_lists_the_valid_ones():
    from chairs_gen.errors import StateError

    obj = generate_object("office_chair", seed=1)
    with pytest.raises(StateError, match="valid joints: seat_lift, seat_swivel, back_recline"):
        obj.state({"nope": 1.0})
