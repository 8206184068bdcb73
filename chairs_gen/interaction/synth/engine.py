"""The synthetic interaction engine: batched optimisation of SMPL-X parameters for a pose program.

For B (object state, program) pairs at once:
1. start from the program's template pose with random variation, a random body shape, the trunk
   leaning as the program (or the backrest) says, the pelvis over the seat;
2. optimise translation, root rotation (6D residual) and body pose (axis-angle) with Adam (each
   sample's gradient norm clipped) through the body model on a fixed vertex subset: contact terms
   (vertex groups to object part categories, by the object's per-part SDF), no penetration, anatomical joint limits, closeness to the
   template (naturalness), the pelvis over the seat (balance), the trunk along the backrest for
   programs that lean on it, and optional pulls (resting feet to the floor, or to the foot ring
   on a seat higher than 58 cm);
3. clamp joints into their limits, remove remaining penetration (the paper's post-processing) from
   the bodies more than 1.5 cm deep;
4. check validity on the full mesh: body-side penetration (object and floor) < 2 cm, every contact
   within 2 cm, seated bodies' pelvis over the seat, and for programs that lean on the backrest,
   the trunk within 10 degrees of its recline.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import torch
from smplx.lbs import batch_rodrigues

from chairs_gen.body.frames import NATIVE_TO_CANONICAL
from chairs_gen.body.model import BodyModel
from chairs_gen.body.params import NUM_BETAS, BodyParams
from chairs_gen.geometry import matrix_to_axis_angle, rotation_6d_to_matrix
from chairs_gen.interaction.measures import CONTACT_THRESHOLD
from chairs_gen.interaction.removal import RemovalConfig, remove_penetration
from chairs_gen.interaction.synth.anatomy import clamp_to_limits, joint, limit_violation
from chairs_gen.errors import ChairsGenError
from chairs_gen.interaction.synth.programs import FLOOR, PROGRAMS, Contact, Program, applicable, inapplicable_reason
from chairs_gen.objects.articulated import ArticulatedObject

DEG = math.pi / 180
MAX_PENETRATION = 0.02
MAX_TRUNK_DEVIATION = 10 * math.pi / 180  # leaning on a backrest: the trunk follows it this closely
PELVIS, NECK = 0, 12
HIGH_SEAT = 0.58  # seats above this (bar stools) use a contact's `on_high_seat` target instead
GROUP_SUBSET = 64  # vertices per contact group used during optimisation
SPREAD = 400  # evenly spread vertices for the no-penetration term


@dataclass(frozen=True)
class SynthConfig:
    steps: int = 40
    learning_rate: float = 0.03
    # each sample's gradient norm is clipped to this before the Adam step: one step into the seat
    # makes a penetration gradient ~100x the usual, and Adam's second-moment estimate then
    # remembers it for the rest of the solve, shrinking every later step (bodies froze ~5-15 cm
    # above the seat: the main reason for rejection before this clip)
    gradient_clip: float = 20.0
    contact_weight: float = 40.0
    penetration_weight: float = 200.0
    limit_weight: float = 10.0
    prior_weight: float = 0.3
    balance_weight: float = 20.0
    trunk_weight: float = 20.0
    shape_sd: float = 1.0
    remove_penetration: bool = True
    removal_threshold: float = 0.015  # bodies deeper than this get the penetration removal pass


@dataclass
class SynthResult:
    params: BodyParams
    valid: torch.Tensor  # (B,) bool
    penetration: torch.Tensor  # (B,) body-side max depth, m
    contact_distance: torch.Tensor  # (B, C) per required contact, m
    states: torch.Tensor  # (B, J)
    programs: list[str]  # the program of each sample


def clip_per_sample(parameters: Sequence[torch.Tensor], max_norm: float) -> None:
    """Scale each sample's gradient (row b of every parameter, together) to norm <= `max_norm`, in place."""
    norm = sum(p.grad.square().flatten(1).sum(1) for p in parameters).sqrt()
    scale = (max_norm / norm.clamp(min=1e-12)).clamp(max=1.0)
    for p in parameters:
        p.grad.mul_(scale.reshape(-1, *[1] * (p.grad.ndim - 1)))


def _rot_y(angle: torch.Tensor) -> torch.Tensor:
    """Rotations about the canonical +Y (the seated person's left) axis, (B, 3, 3)."""
    c, s, z, o = torch.cos(angle), torch.sin(angle), torch.zeros_like(angle), torch.ones_like(angle)
    return torch.stack([torch.stack([c, z, s], -1), torch.stack([z, o, z], -1), torch.stack([-s, z, c], -1)], -2)


def _rot_z(angle: torch.Tensor) -> torch.Tensor:
    c, s, z, o = torch.cos(angle), torch.sin(angle), torch.zeros_like(angle), torch.ones_like(angle)
    return torch.stack([torch.stack([c, -s, z], -1), torch.stack([s, c, z], -1), torch.stack([z, z, o], -1)], -2)


def back_lean(obj: ArticulatedObject, states: torch.Tensor) -> torch.Tensor:
    """(B,) how far the backrest leans back from vertical (rad), from its part frame's Z axis."""
    index = [i for i, c in enumerate(obj.part_categories) if c == "chair_back"][0]
    axis = obj.part_transforms(states)[:, index, :3, 2]
    return torch.atan2(-axis[:, 0], axis[:, 2])


def trunk_lean(joints: torch.Tensor) -> torch.Tensor:
    """(B,) backward lean of the pelvis-to-neck line from vertical (rad), canonical frame."""
    trunk = joints[:, NECK] - joints[:, PELVIS]
    return torch.atan2(-trunk[:, 0], trunk[:, 2])


def leg_flexion(joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Anatomical hip and knee flexion (B, 2) in degrees, left and right, from joint positions:
    hip = the thigh against the trunk's downward direction (0 standing), knee = 180 - the angle
    at the knee between thigh and shin (0 straight)."""
    def angle(u, v):
        cos = (u * v).sum(-1) / (u.norm(dim=-1) * v.norm(dim=-1)).clamp(min=1e-9)
        return torch.rad2deg(torch.acos(cos.clamp(-1, 1)))

    down = joints[:, PELVIS] - joints[:, NECK]
    hips, knees = [], []
    for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
        thigh = joints[:, knee] - joints[:, hip]
        hips.append(angle(thigh, down))
        knees.append(180 - angle(-thigh, joints[:, ankle] - joints[:, knee]))
    return torch.stack(hips, 1), torch.stack(knees, 1)


def _posed_vertices(obj: ArticulatedObject, states: torch.Tensor, category: str) -> list[torch.Tensor]:
    """Per state, the vertices (M, 3) of all parts of `category` (empty if none)."""
    transforms = obj.part_transforms(states)
    ids = [i for i, c in enumerate(obj.part_categories) if c == category]
    local = [torch.as_tensor(obj.parts[i].mesh.vertices, dtype=transforms.dtype) for i in ids]
    return [torch.cat([v @ transforms[b, i, :3, :3].T + transforms[b, i, :3, 3] for i, v in zip(ids, local)])
            if ids else torch.zeros(0, 3) for b in range(states.shape[0])]


def seat_footprint(obj: ArticulatedObject, states: torch.Tensor) -> torch.Tensor:
    """(B, 2, 3) bounding box of the seat parts at each state."""
    return torch.stack([torch.stack([v.amin(0), v.amax(0)]) for v in _posed_vertices(obj, states, "chair_seat")])


def seat_width(obj: ArticulatedObject) -> float | None:
    """Width of the seat across the sitting direction (canonical Y) at the default state."""
    if "chair_seat" not in obj.part_categories:
        return None
    box = seat_footprint(obj, obj.default_state[None])[0]
    return float(box[1, 1] - box[0, 1])


def applicable_programs(obj: ArticulatedObject) -> list[Program]:
    """The programs `obj` supports (its parts, its seat width), in `PROGRAMS` order."""
    width, categories = seat_width(obj), set(obj.part_categories)
    return [p for p in PROGRAMS.values() if applicable(p, categories, width)]


def usable_seat(obj: ArticulatedObject, states: torch.Tensor, heights: torch.Tensor,
                footprint: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(B,) rear and front x of the sitting area: from the backrest's front face just above the
    seat (or the seat's rear edge, from `seat_footprint`) to the seat's front edge."""
    rear = footprint[:, 0, 0].clone()
    for b, v in enumerate(_posed_vertices(obj, states, "chair_back")):
        near = v[(v[:, 2] > heights[b] + 0.05) & (v[:, 2] < heights[b] + 0.35)]
        if len(near):
            rear[b] = torch.maximum(rear[b], near[:, 0].max())
    return rear, footprint[:, 1, 0]


def sample_states(obj: ArticulatedObject, program: Program, n: int, generator: torch.Generator) -> torch.Tensor:
    """(n, J) states uniform within limits, narrowed where the program needs a part moved."""
    states = obj.random_states(n, generator)
    for i, j in enumerate(obj.movable_joints):
        category = next((p.category for p in obj.parts if p.name == j.child), None)
        if category in program.part_states:
            lo, hi = program.part_states[category]
            u = lo + (hi - lo) * torch.rand(n, generator=generator)
            states[:, i] = j.lower + u * (j.upper - j.lower)
    return states


def _uniform(bounds, n, generator) -> torch.Tensor:
    lo, hi = bounds
    return lo + (hi - lo) * torch.rand(n, generator=generator)


def contact_distance(contact: Contact, vertices: torch.Tensor, part_distance: torch.Tensor,
                     categories: list[str]) -> torch.Tensor:
    """(B, G) distance of a group's vertices (B, G, 3) to the contact's target: the floor plane, or
    the nearest part of the target categories (from `part_distance` (B, G, P))."""
    if contact.categories == (FLOOR,):
        return vertices[..., 2]
    mask = torch.tensor([c in contact.categories for c in categories])
    return part_distance[..., mask].min(-1).values


class Synthesizer:
    """Generates interactions of one body model with objects, program by program."""

    def __init__(self, body: BodyModel, config: SynthConfig = SynthConfig(), seed: int = 0):
        self.body, self.config = body, config
        self.seed = seed
        groups = body.vertex_groups
        g = torch.Generator().manual_seed(12345)

        def subset(ids: torch.Tensor, k: int) -> torch.Tensor:
            return ids if len(ids) <= k else ids[torch.randperm(len(ids), generator=g)[:k]].sort().values

        self.group_ids = {name: subset(ids, GROUP_SUBSET) for name, ids in groups.items()}
        spread = torch.linspace(0, body.num_vertices - 1, SPREAD).long()
        self.watched = torch.unique(torch.cat([spread, *self.group_ids.values()]))
        position = {int(v): i for i, v in enumerate(self.watched)}
        self.group_slots = {name: torch.tensor([position[int(v)] for v in ids]) for name, ids in self.group_ids.items()}

    # ------------------------------------------------------------------ initialisation
    def _initial(self, obj, program: Program, states, generator):
        n = states.shape[0]
        pose = torch.zeros(n, 21, 3)
        for name, degrees in program.pose.items():
            pose[:, joint(name)] = torch.tensor(degrees) * DEG
        if program.follow_back:
            lean = back_lean(obj, states) - _uniform((0.0, 4.0), n, generator) * DEG
        else:
            lean = _uniform(program.trunk_lean, n, generator) * DEG
        hip = _uniform(program.hip_flexion, n, generator) * DEG
        # `hip` is the thighs' angle from straight down in the world; leaning the trunk back turns
        # the pelvis with it, which already swings the thighs forward by the lean, so the hips
        # flex by that much less (reclining opens the hip angle)
        for side in ("left_hip", "right_hip"):
            pose[:, joint(side), 0] = -(hip - lean)
        pose = pose + torch.randn(n, 21, 3, generator=generator) * program.jitter * DEG
        pose = clamp_to_limits(pose)
        betas = (torch.randn(n, NUM_BETAS, generator=generator) * self.config.shape_sd).clamp(-2.5, 2.5)
        yaw = _uniform(program.yaw, n, generator) * DEG
        orient = _rot_z(yaw) @ _rot_y(-lean) @ NATIVE_TO_CANONICAL
        depth = _uniform(program.seat_depth, n, generator)
        return pose, betas, orient, depth

    def _params(self, transl, orient, pose, betas) -> BodyParams:
        n = transl.shape[0]
        eye = torch.eye(3).expand(n, 15, 3, 3)
        return BodyParams(transl, orient, batch_rodrigues(pose.reshape(-1, 3)).reshape(n, 21, 3, 3), eye, eye, betas)

    # ------------------------------------------------------------------ solve
    def solve(self, obj: ArticulatedObject, programs: Program | Sequence[Program], states: torch.Tensor,
              generator: torch.Generator) -> SynthResult:
        """Optimise one body per state; `programs` is one program for all, or one per state (a
        batch may mix programs: each sample gets its own template, placement and contacts)."""
        cfg = self.config
        n = states.shape[0]
        programs = [programs] * n if isinstance(programs, Program) else list(programs)
        categories = obj.part_categories
        rows = {}
        for i, program in enumerate(programs):
            rows.setdefault(program.name, (program, []))[1].append(i)
        pose0, betas = torch.zeros(n, 21, 3), torch.zeros(n, NUM_BETAS)
        orient0, depth = torch.zeros(n, 3, 3), torch.zeros(n)
        for program, index in rows.values():  # in order of first appearance: deterministic
            index = torch.tensor(index)
            pose0[index], betas[index], orient0[index], depth[index] = self._initial(obj, program, states[index], generator)
        standing = torch.tensor([p.standing for p in programs])
        follow = torch.tensor([p.follow_back for p in programs])
        backrest = back_lean(obj, states) if follow.any() else None
        contacts = list(dict.fromkeys(c for p in programs for c in p.contacts))
        uses = torch.tensor([[c in p.contacts for c in contacts] for p in programs], dtype=torch.float32)  # (n, C)
        footprint = seat_footprint(obj, states)
        heights = obj.seat_heights(states)
        high_seat = heights > HIGH_SEAT
        rear, front = usable_seat(obj, states, heights, footprint)
        target_x = rear + (front - rear) * depth
        with torch.no_grad():
            rest = self.body(self._params(torch.zeros(n, 3), orient0, pose0, betas), vertex_ids=self.watched)
        glute = rest.vertices[:, self.group_slots["gluteus"]]
        rearmost = torch.cat([glute, rest.vertices[:, self.group_slots["back"]]], 1)[..., 0].amin(1)
        seated_at = torch.stack([target_x - rearmost, -glute[..., 1].mean(1), heights - glute[..., 2].amin(1) + 0.01], -1)
        # standing: beside the seat's right edge, by the backrest, feet on the floor
        feet = rest.vertices[:, self.group_slots["feet"]]
        standing_at = torch.stack([rear + 0.05 - rest.joints[:, 0, 0], footprint[:, 0, 1] - 0.22 - rest.joints[:, 0, 1],
                                   -feet[..., 2].amin(1)], -1)
        transl0 = torch.where(standing[:, None], standing_at, seated_at)

        transl = transl0.clone().requires_grad_(True)
        d_orient = torch.zeros(n, 6, requires_grad=True)
        pose = pose0.clone().requires_grad_(True)
        identity_6d = torch.tensor([1.0, 0.0, 0.0, 0.0, 1.0, 0.0])
        optimiser = torch.optim.Adam([transl, d_orient, pose], lr=cfg.learning_rate)
        for _ in range(cfg.steps):
            orient = orient0 @ rotation_6d_to_matrix(identity_6d + d_orient)
            out = self.body(self._params(transl, orient, pose, betas), vertex_ids=self.watched)
            part_distance = obj.part_sdf(out.vertices, states)  # (n, W, P)
            distance = part_distance.min(-1).values
            below_floor = (-out.vertices[..., 2]).clamp(min=0)
            loss = cfg.penetration_weight * ((-distance).clamp(min=0).square().sum(1) + below_floor.square().sum(1))
            for c, contact in enumerate(contacts):
                slots = self.group_slots[contact.group]
                d = contact_distance(contact, out.vertices[:, slots], part_distance[:, slots], categories)
                if contact.on_high_seat and set(contact.on_high_seat) <= set(categories):
                    high = Contact(contact.group, contact.on_high_seat)
                    d = torch.where(high_seat[:, None],
                                    contact_distance(high, out.vertices[:, slots], part_distance[:, slots], categories), d)
                closest = torch.topk(d, k=min(10, d.shape[1]), dim=1, largest=False).values
                loss = loss + uses[:, c] * cfg.contact_weight * contact.weight * closest.clamp(min=0).square().mean(1)
            pelvis = out.joints[:, 0, :2]
            over_feet = ((pelvis - out.vertices[:, self.group_slots["feet"], :2].mean(1)).norm(dim=-1) - 0.05).clamp(min=0)
            off_seat = ((footprint[:, 0, :2] + 0.03 - pelvis).clamp(min=0)
                        + (pelvis - footprint[:, 1, :2] + 0.03).clamp(min=0)).square().sum(1)
            loss = loss + cfg.balance_weight * torch.where(standing, over_feet.square(), off_seat)
            if backrest is not None:
                loss = loss + follow * cfg.trunk_weight * (trunk_lean(out.joints) - backrest).square()
            loss = (loss + cfg.limit_weight * limit_violation(pose)
                    + cfg.prior_weight * (pose - pose0).square().sum((1, 2)) + cfg.prior_weight * d_orient.square().sum(1))
            optimiser.zero_grad()
            loss.sum().backward()
            clip_per_sample([transl, d_orient, pose], cfg.gradient_clip)
            optimiser.step()
        with torch.no_grad():
            orient = orient0 @ rotation_6d_to_matrix(identity_6d + d_orient)
            params = self._params(transl.detach(), orient, clamp_to_limits(pose.detach()), betas)
        result = self._check(obj, programs, params, states, footprint)
        deep = torch.nonzero(result.penetration > cfg.removal_threshold).reshape(-1)
        if cfg.remove_penetration and len(deep):  # only where it is needed: it costs as much as the solve
            fixed = remove_penetration(params.map(lambda t: t[deep]), self.body, obj, states[deep],
                                       RemovalConfig(steps=40, learning_rate=0.006, spread_vertices=300, near_vertices=512))
            # the removal turns joints a little: keep every joint inside its limits
            aa = clamp_to_limits(matrix_to_axis_angle(fixed.body_pose.double()).float())
            fixed = self._params(fixed.transl, fixed.global_orient, aa, fixed.betas)
            params = params.map(lambda t: t.clone())
            for name in ("transl", "global_orient", "body_pose"):
                getattr(params, name)[deep] = getattr(fixed, name)
            result = self._check(obj, programs, params, states, footprint)
        return result

    def _check(self, obj, programs: list[Program], params, states, footprint) -> SynthResult:
        required = list(dict.fromkeys(c for p in programs for c in p.contacts if c.required))
        with torch.no_grad():
            out = self.body(params)
            part_distance = obj.part_sdf(out.vertices, states)
            penetration = (-part_distance.min(-1).values).clamp(min=0).amax(1)
            penetration = torch.maximum(penetration, (-out.vertices[..., 2]).clamp(min=0).amax(1))  # the floor too
            distances = torch.zeros(len(programs), len(required))
            for c, contact in enumerate(required):
                group = self.body.vertex_groups[contact.group]
                d = contact_distance(contact, out.vertices[:, group], part_distance[:, group], obj.part_categories)
                uses = torch.tensor([contact in p.contacts for p in programs])
                distances[:, c] = torch.where(uses, d.amin(1).clamp(min=0), torch.zeros(()))
            valid = (penetration < MAX_PENETRATION) & (distances < CONTACT_THRESHOLD).all(1)
            follow = torch.tensor([p.follow_back for p in programs])
            if follow.any():
                aligned = (trunk_lean(out.joints) - back_lean(obj, states)).abs() < MAX_TRUNK_DEVIATION
                valid &= aligned | ~follow
            hip, knee = leg_flexion(out.joints)
            for i, p in enumerate(programs):  # the program's accepted leg posture (issue: realism)
                for measured, bounds in ((hip[i], p.hip_range), (knee[i], p.knee_range)):
                    if bounds is not None and not ((measured > bounds[0]) & (measured < bounds[1])).all():
                        valid[i] = False
            seated = torch.tensor([not p.standing for p in programs])
            pelvis = out.joints[:, PELVIS, :2]
            on_seat = ((pelvis >= footprint[:, 0, :2]) & (pelvis <= footprint[:, 1, :2])).all(1)
            valid &= on_seat | ~seated
        return SynthResult(params, valid, penetration, distances, states, [p.name for p in programs])

    def generate(self, obj: ArticulatedObject, program: Program | Sequence[Program], n: int | None = None,
                 seed: int = 0) -> SynthResult:
        """`n` attempts of `program` (or one attempt per entry of a list of programs) on `obj`, at
        states sampled for each program; deterministic by seed."""
        programs = [program] * n if isinstance(program, Program) else list(program)
        unique = list({p.name: p for p in programs}.values())
        width = seat_width(obj)
        for p in unique:
            reason = inapplicable_reason(p, set(obj.part_categories), width)
            if reason:
                raise ChairsGenError(f"{obj.name}: program {p.name!r} {reason}")
        generator = torch.Generator().manual_seed(seed)
        states = torch.zeros(len(programs), obj.num_joints)
        for p in unique:
            index = torch.tensor([i for i, q in enumerate(programs) if q.name == p.name])
            states[index] = sample_states(obj, p, len(index), generator)
        return self.solve(obj, programs, states, generator)
