"""Pose programs: the CHAIRS capture instructions turned into optimisation targets.

A program gives a template pose (local axis-angle per joint, degrees, SMPL-X rest-frame
conventions of `anatomy.py`), where on the seat the pelvis goes, how the trunk leans (its own angle,
or the backrest's), which body vertex groups must touch which object part categories, which parts
the object needs, and how much every joint is randomised.
"""

from __future__ import annotations

from dataclasses import dataclass, field


FLOOR = "floor"  # a contact "category" meaning the floor plane z = 0


@dataclass(frozen=True)
class Contact:
    group: str  # a BodyModel vertex group
    categories: tuple[str, ...]  # object part categories it must touch, or (FLOOR,)
    weight: float = 1.0
    required: bool = True  # checked for validity; optional contacts only pull (feet to a reachable floor)
    on_high_seat: tuple[str, ...] = ()  # target instead, on seats too high to reach the floor from


# resting feet: on the floor, or on the foot ring (part of the base) of a bar stool
FEET_ON_FLOOR = Contact("feet", (FLOOR,), 0.5, required=False, on_high_seat=("chair_base",))


def sym(part: str, x: float, y: float = 0.0, z: float = 0.0) -> dict[str, tuple[float, float, float]]:
    """The same joint on both sides, mirrored (y and z flip sign on the right)."""
    return {f"left_{part}": (x, y, z), f"right_{part}": (x, -y, -z)}


@dataclass(frozen=True)
class Program:
    name: str
    instruction: str  # the CHAIRS instruction(s) it stands for
    pose: dict[str, tuple[float, float, float]]
    contacts: tuple[Contact, ...]
    requires: tuple[str, ...] = ("chair_seat",)
    excludes: tuple[str, ...] = ()  # parts that make the program impossible (arms block sitting sideways)
    standing: bool = False  # stands beside the object (feet on the floor) instead of sitting
    # where the body's rearmost point (buttocks or back) sits along the usable seat depth:
    # 0 = against the backrest (or the seat's rear edge), 1 = the front edge
    seat_depth: tuple[float, float] = (0.03, 0.15)
    trunk_lean: tuple[float, float] = (0.0, 10.0)  # degrees backwards from vertical
    follow_back: bool = False  # lean as the backrest does (minus a little)
    yaw: tuple[float, float] = (-8.0, 8.0)  # heading of the body relative to +X, degrees
    jitter: float = 6.0  # degrees of random variation on every joint
    hip_flexion: tuple[float, float] = (85.0, 100.0)  # thighs' angle from straight down, degrees
    # articulation the program needs: part category -> range of its joints, as fractions of the limits
    part_states: dict[str, tuple[float, float]] = field(default_factory=dict)
    # accepted anatomical hip and knee flexion of the result (degrees, both legs); None: any
    hip_range: tuple[float, float] | None = None
    knee_range: tuple[float, float] | None = None
    min_seat_width: float = 0.0  # m, across the seat (canonical Y): lying needs a long seat


ARMS_DOWN = {**sym("shoulder", 0, -10, -70), **sym("elbow", 0, -25, 0)}
HANDS_ON_THIGHS = {**sym("shoulder", 0, -35, -65), **sym("elbow", 0, -60, 0)}
KNEES = sym("knee", 80)

PROGRAMS = {
    p.name: p
    for p in (
        Program("sit_upright", "relax; sit normally", {**KNEES, **HANDS_ON_THIGHS},
                (Contact("gluteus", ("chair_seat",)), Contact("thighs", ("chair_seat",), 0.5), FEET_ON_FLOOR),
                hip_flexion=(92.0, 105.0), hip_range=(60.0, 120.0), knee_range=(60.0, 130.0)),
        Program("lean_back", "lean on the back and recline it", {**KNEES, **HANDS_ON_THIGHS, **sym("knee", 70)},
                (Contact("gluteus", ("chair_seat",)), Contact("back", ("chair_back",)), FEET_ON_FLOOR),
                requires=("chair_seat", "chair_back"), seat_depth=(0.0, 0.04), follow_back=True,
                hip_flexion=(95.0, 110.0)),
        Program("lean_forward", "think with your head lowered; elbows on the knees",
                {**sym("knee", 95), **sym("shoulder", 0, -60, -55), **sym("elbow", 0, -100, 0),
                 "spine1": (15, 0, 0), "spine2": (10, 0, 0), "neck": (20, 0, 0)},
                (Contact("gluteus", ("chair_seat",)), FEET_ON_FLOOR), trunk_lean=(-30.0, -15.0), hip_flexion=(70.0, 85.0)),
        Program("perch_front", "sit on the front edge", {**sym("knee", 100), **HANDS_ON_THIGHS},
                (Contact("gluteus", ("chair_seat",)), FEET_ON_FLOOR), seat_depth=(0.5, 0.6), trunk_lean=(-5.0, 5.0)),
        Program("hands_on_seat", "hands on the seat", {**KNEES, **sym("shoulder", 0, -5, -80), **sym("elbow", 0, -5, 0)},
                (Contact("gluteus", ("chair_seat",)), Contact("left_hand", ("chair_seat",)),
                 Contact("right_hand", ("chair_seat",)), FEET_ON_FLOOR), seat_depth=(0.15, 0.3)),
        Program("arms_on_armrests", "arms on the armrests",
                {**KNEES, **sym("shoulder", 0, -20, -60), **sym("elbow", 0, -80, 0)},
                (Contact("gluteus", ("chair_seat",)), Contact("left_forearm", ("chair_arm_left",)),
                 Contact("right_forearm", ("chair_arm_right",)), FEET_ON_FLOOR),
                requires=("chair_seat", "chair_arm_left", "chair_arm_right"), seat_depth=(0.02, 0.12)),
        Program("feet_on_footrest", "feet on the footrest (calves and feet rest on it)",
                {**sym("knee", 20), **HANDS_ON_THIGHS},
                (Contact("gluteus", ("chair_seat",)), Contact("lower_legs", ("footrest",))),
                requires=("chair_seat", "chair_back", "footrest"), seat_depth=(0.0, 0.05), follow_back=True,
                hip_flexion=(95.0, 110.0), part_states={"footrest": (0.75, 1.0)}),
        Program("cross_legs", "change leg pose: knee over knee",
                {**KNEES, **HANDS_ON_THIGHS, "left_hip": (0, -10, -22), "left_knee": (85, 0, 0)},
                (Contact("gluteus", ("chair_seat",)),), seat_depth=(0.03, 0.15)),
        Program("twist_talk_behind", "talk to the person behind you; sit twisted",
                {**KNEES, **HANDS_ON_THIGHS, "spine1": (0, 12, 0), "spine2": (0, 12, 0), "spine3": (0, 12, 0),
                 "neck": (0, 25, 0), "head": (0, 20, 0)},
                (Contact("gluteus", ("chair_seat",)), FEET_ON_FLOOR), requires=("chair_seat", "chair_back")),
        Program("head_on_headrest", "lean the head on the headrest",
                {**KNEES, **HANDS_ON_THIGHS, "neck": (-10, 0, 0)},
                (Contact("gluteus", ("chair_seat",)), Contact("head", ("chair_head",)), FEET_ON_FLOOR),
                requires=("chair_seat", "chair_back", "chair_head"), seat_depth=(0.0, 0.04), follow_back=True,
                hip_flexion=(100.0, 115.0)),
        Program("sit_sideways", "sit sideways on the seat",
                {**KNEES, **HANDS_ON_THIGHS},
                (Contact("gluteus", ("chair_seat",)), FEET_ON_FLOOR), excludes=("chair_arm_left", "chair_arm_right"),
                seat_depth=(0.3, 0.45), yaw=(75.0, 100.0)),
        Program("stretch", "stretch: arms up, legs out",
                {**sym("knee", 25), **sym("shoulder", 0, -20, 75), **sym("elbow", 0, -15, 0)},
                (Contact("gluteus", ("chair_seat",)),), trunk_lean=(5.0, 15.0), hip_flexion=(65.0, 80.0)),
        Program("reach_floor", "pick up an object from the ground",
                {**sym("knee", 90), **sym("shoulder", 0, -40, -80), **sym("elbow", 0, -10, 0),
                 "spine1": (20, 0, 0), "spine2": (15, 0, 0), "spine3": (10, 0, 0)},
                (Contact("gluteus", ("chair_seat",)), Contact("right_hand", (FLOOR,)), FEET_ON_FLOOR),
                seat_depth=(0.2, 0.35), trunk_lean=(-45.0, -30.0), hip_flexion=(65.0, 80.0), jitter=4.0),
        Program("lie_on_sofa", "lie in the chair: lie down along the seat of a sofa or bench",
                {**sym("knee", 35), **sym("shoulder", 0, -10, -75), **sym("elbow", 0, -20, 0), "neck": (10, 0, 0)},
                (Contact("gluteus", ("chair_seat",)), Contact("back", ("chair_seat",), 0.7)),
                requires=("chair_seat",), seat_depth=(0.25, 0.4), trunk_lean=(80.0, 86.0), yaw=(86.0, 94.0),
                hip_flexion=(95.0, 110.0), jitter=4.0, min_seat_width=1.6),
        Program("stand_beside", "walk around the chair; stand beside it holding its back",
                {**sym("knee", 5), **sym("shoulder", 0, -10, -60), **sym("elbow", 0, -40, 0)},
                (Contact("feet", (FLOOR,)), Contact("left_hand", ("chair_back",))),
                requires=("chair_seat", "chair_back"), standing=True, trunk_lean=(-5.0, 5.0),
                hip_flexion=(0.0, 8.0), yaw=(-10.0, 10.0)),
    )
}


def inapplicable_reason(program: Program, categories: set[str], seat_width: float | None = None) -> str | None:
    """Why `program` cannot run on an object with these part `categories` and seat width (m;
    None: unknown, too narrow for programs that need a long seat), or None when it can."""
    missing = sorted(set(program.requires) - categories)
    if missing:
        return f"needs parts {', '.join(missing)}"
    excluded = sorted(set(program.excludes) & categories)
    if excluded:
        return f"excludes parts {', '.join(excluded)}"
    if program.min_seat_width and (seat_width is None or seat_width < program.min_seat_width):
        return f"needs a seat at least {program.min_seat_width} m wide (this one: {seat_width or 0:.2f} m)"
    return None


def applicable(program: Program, categories: set[str], seat_width: float | None = None) -> bool:
    """The object has the parts the program needs, none it excludes, and a wide enough seat."""
    return inapplicable_reason(program, categories, seat_width) is None
