"""URDF objects: loading through yourdfpy (with the checks yourdfpy leaves to the caller) and writing.

Loading accepts mesh, box, cylinder and sphere geometry, `package://` and relative mesh paths, and
revolute / continuous / prismatic / fixed joints. Each link with geometry becomes one part whose
category comes from its label in a PartNet-Mobility `semantics.txt` beside the URDF, where there is
one and it names a CHAIRS part, and otherwise from the link name. Where no link is a seat, the
faces of the links that name no part (or only `base`, which URDFs call their root link, as in
`base_link`) get categories from the geometry (`part_labels`).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path

import numpy as np
import trimesh
import yourdfpy
from lxml import etree

from chairs_gen.errors import ObjectLoadError
from chairs_gen.objects.articulated import ArticulatedObject, Joint, Part
from chairs_gen.objects.categories import category_from_link_name
from chairs_gen.objects.checks import check_mesh, check_units, warn_not_watertight
from chairs_gen.objects.mesh import axes_rotation, facing_turn, seat_centring
from chairs_gen.objects.part_labels import labelled_parts

SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")
# yourdfpy only logs unresolvable mesh paths; this loader checks them itself and raises instead.
logging.getLogger("yourdfpy").setLevel(logging.ERROR)
CYLINDER_SECTIONS = 64
SEMANTICS = "semantics.txt"  # PartNet-Mobility: one "<link> <joint type> <part label>" per line
# categories a link name can give that say nothing of where the seat is: relabelled when no link is a seat
UNSPECIFIC = ("other", "chair_base")


def read_semantics(path: Path) -> dict[str, str]:
    """Link name -> part label from a PartNet-Mobility `semantics.txt` ({} without the file)."""
    if not path.is_file():
        return {}
    labels = {}
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        words = line.split()
        if not words:
            continue
        if len(words) not in (2, 3):
            raise ObjectLoadError(f"{path}:{number}: expected '<link> <joint type> <part label>', got {line.strip()!r}")
        labels[words[0]] = words[-1]
    return labels


def link_category(link: str, semantics: dict[str, str]) -> str:
    """The CHAIRS category of `link`: its `semantics.txt` label's where that names one, else its name's."""
    category = category_from_link_name(semantics[link]) if link in semantics else "other"
    return category if category != "other" else category_from_link_name(link)


def _geometry_mesh(geometry: yourdfpy.Geometry, urdf_path: Path, where: str) -> trimesh.Trimesh:
    if geometry.box is not None:
        return trimesh.creation.box(extents=geometry.box.size)
    if geometry.cylinder is not None:
        return trimesh.creation.cylinder(geometry.cylinder.radius, geometry.cylinder.length, sections=CYLINDER_SECTIONS)
    if geometry.sphere is not None:
        return trimesh.creation.icosphere(subdivisions=3, radius=geometry.sphere.radius)
    if geometry.mesh is not None:
        filename = yourdfpy.filename_handler_magic(geometry.mesh.filename, dir=str(urdf_path.parent))
        if not os.path.isfile(filename):
            raise ObjectLoadError(f"{urdf_path}: {where}: mesh file {geometry.mesh.filename!r} not found")
        try:
            mesh = trimesh.load(filename, force="mesh", process=False)
        except Exception as exc:  # trimesh raises many types for unreadable files
            raise ObjectLoadError(f"{filename}: cannot read mesh ({exc})") from None
        mesh = check_mesh(mesh, filename, warn_open=False)  # said once per URDF, in load_urdf
        if geometry.mesh.scale is not None:
            mesh.apply_scale(geometry.mesh.scale)
        return mesh
    raise ObjectLoadError(f"{urdf_path}: {where}: geometry has no box, cylinder, sphere or mesh")


def merge_meshes(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One mesh from several: a watertight union (manifold3d) when every input is watertight."""
    if len(meshes) == 1:
        return meshes[0]
    if all(m.is_watertight for m in meshes):
        return trimesh.boolean.union(meshes, engine="manifold")
    return trimesh.util.concatenate(meshes)


def _check_tree(robot: yourdfpy.Robot, path: Path) -> str:
    """The single root of the link tree; errors for cycles, several roots, unknown links."""
    links = [link.name for link in robot.links]
    if not links:
        raise ObjectLoadError(f"{path}: the URDF has no links")
    parent_of: dict[str, str] = {}
    for joint in robot.joints:
        for end in (joint.parent, joint.child):
            if end not in links:
                raise ObjectLoadError(f"{path}: joint {joint.name!r} refers to unknown link {end!r}")
        if joint.child in parent_of:
            raise ObjectLoadError(f"{path}: link {joint.child!r} has several parent joints (the links form a cycle or a graph, not a tree)")
        parent_of[joint.child] = joint.parent
    roots = [link for link in links if link not in parent_of]
    if not roots:
        raise ObjectLoadError(f"{path}: the links form a cycle (no root link)")
    if len(roots) > 1:
        raise ObjectLoadError(f"{path}: the URDF has several roots ({', '.join(roots)}); it must be one tree")
    for link in links:  # walk up from every link: a cycle never reaches the root
        seen = set()
        while link in parent_of:
            if link in seen:
                raise ObjectLoadError(f"{path}: the links form a cycle through {link!r}")
            seen.add(link)
            link = parent_of[link]
    return roots[0]


def load_urdf(path: str | os.PathLike, *, scale: float = 1.0, family: str | None = None,
              metadata: dict | None = None, name: str | None = None,
              ground_link: str | None = None, part_labels: bool = True, up_axis: str | None = None,
              front_axis: str | None = None, seat_origin: bool = True) -> ArticulatedObject:
    """Load a URDF as an `ArticulatedObject` (standing on the floor, z = 0, at its default state).
    `up_axis` / `front_axis`: the root link's axes that point up (None: z) and the way a seated
    person faces (`mesh.axes_rotation`); the root's meshes and child joints are turned so that
    they are +Z / +X.
    `front_axis` "auto": found from the back at the default state (`mesh.facing_turn`); None: x,
    with a warning where the back says otherwise.
    `part_labels`: where no link is a seat (by its `semantics.txt` label or its name), the faces of
    the links that are `other` or `chair_base` (`UNSPECIFIC`) get categories guessed from the
    object's geometry at its default state (`part_labels.labelled_parts`), as a plain mesh's; the
    other links keep theirs; and with `seat_origin` the rest placement moves in x and y to put the
    origin under the seat's centre (`mesh.seat_centring`; False: the root stays over the origin, as
    in an object this project wrote, whose bodies are stored in that frame). False: every link
    keeps its name's category."""
    path = Path(path)
    if not path.is_file():
        raise ObjectLoadError(f"{path}: no such file")
    try:
        etree.parse(str(path))
    except etree.XMLSyntaxError as exc:
        raise ObjectLoadError(f"{path}: malformed URDF XML ({exc})") from None
    try:
        robot = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False).robot
    except Exception as exc:  # yourdfpy raises assorted errors for invalid documents
        raise ObjectLoadError(f"{path}: invalid URDF ({exc})") from None
    root = _check_tree(robot, path)

    joints = []
    for j in robot.joints:
        if j.type not in SUPPORTED_JOINTS:
            raise ObjectLoadError(f"{path}: joint {j.name!r} is {j.type}; supported types: {', '.join(SUPPORTED_JOINTS)}")
        if j.mimic is not None:
            raise ObjectLoadError(f"{path}: joint {j.name!r} mimics another joint; mimic joints are not supported")
        origin = np.eye(4) if j.origin is None else np.array(j.origin, dtype=np.float64)
        origin[:3, 3] *= scale
        axis = np.array([1.0, 0.0, 0.0]) if j.axis is None else np.asarray(j.axis, dtype=np.float64)
        lower = upper = 0.0
        if j.type in ("revolute", "prismatic"):
            if j.limit is None or j.limit.lower is None or j.limit.upper is None:
                raise ObjectLoadError(f"{path}: {j.type} joint {j.name!r} needs <limit lower=.. upper=..>")
            lower, upper = float(j.limit.lower), float(j.limit.upper)
            if j.type == "prismatic":
                lower, upper = lower * scale, upper * scale
            if lower > upper:
                raise ObjectLoadError(f"{path}: joint {j.name!r} has lower limit {lower:g} > upper {upper:g}")
        joints.append(Joint(j.name, j.type, j.parent, j.child, origin, axis, lower, upper))

    semantics = read_semantics(path.parent / SEMANTICS)
    parts = []
    for link in robot.links:
        geometries = [(v.origin, v.geometry) for v in link.visuals if v.geometry is not None]
        if not geometries:
            geometries = [(c.origin, c.geometry) for c in link.collisions if c.geometry is not None]
        meshes = []
        for origin, geometry in geometries:
            mesh = _geometry_mesh(geometry, path, f"link {link.name!r}")
            if origin is not None:
                mesh.apply_transform(origin)
            meshes.append(mesh)
        if meshes:
            mesh = merge_meshes(meshes)
            mesh.apply_scale(scale)
            parts.append(Part(link.name, link_category(link.name, semantics), mesh))
    if not parts:
        raise ObjectLoadError(f"{path}: no link has geometry")
    open_links = [p.name for p in parts if not p.mesh.is_watertight]
    if open_links:  # one line, not one per mesh file (a PartNet-Mobility link has dozens)
        shown = ", ".join(open_links[:5]) + (f" and {len(open_links) - 5} more" if len(open_links) > 5 else "")
        several = len(open_links) > 1
        warn_not_watertight(f"{path}: link{'s' if several else ''} {shown} {'are' if several else 'is'}")

    root_from_source = np.diag([scale, scale, scale, 1.0])  # each turn of the root below is composed onto it

    def build(parts, joints, root_placement=None):
        obj = ArticulatedObject(name or robot.name or path.stem, [l.name for l in robot.links], parts, joints,
                                family=family, metadata=metadata, source=str(path), ground_link=ground_link,
                                root_from_source=root_from_source, root_placement=root_placement)
        return obj, obj.part_transforms(obj.default_state[None])[0].detach().cpu().double().numpy()

    to_canonical = axes_rotation(up_axis or "z", front_axis)
    parts, joints = turned_root(parts, joints, root, to_canonical)
    root_from_source = to_canonical @ root_from_source
    obj, world_t_part = build(parts, joints)
    check_units(obj.bounds(), str(path))
    turn = facing_turn([p.mesh for p in parts], world_t_part, to_canonical, front_axis, str(path))
    if not np.array_equal(turn, np.eye(4)):
        parts, joints = turned_root(parts, joints, root, turn)
        root_from_source = turn @ root_from_source
        obj, world_t_part = build(parts, joints)
    if part_labels and not any(p.category == "chair_seat" for p in parts):
        parts = labelled_parts(parts, world_t_part, relabel=[p.category in UNSPECIFIC for p in parts])
        # a URDF that names no seat comes from elsewhere, its root anywhere: its rest placement (the
        # labels leave the geometry as it was) moves to put the origin under the seat, as a mesh's
        # (the links' kinematics unchanged)
        placement = seat_centring([p.mesh for p in parts], world_t_part) @ obj.rest_placement if seat_origin else None
        obj, _ = build(parts, joints, placement)
    return obj


def turned_root(parts: list[Part], joints: list[Joint], root: str, transform: np.ndarray):
    """`parts` and `joints` with the root link's frame turned by `transform` (4x4): its meshes, and
    the origins of the joints it is the parent of (the rest hang from those). The identity leaves
    them as they are (no mesh copied: the usual Z-up, +X-front URDF)."""
    if np.array_equal(transform, np.eye(4)):
        return parts, joints
    parts = [dataclasses.replace(p, mesh=p.mesh.copy().apply_transform(transform)) if p.name == root else p
             for p in parts]
    joints = [dataclasses.replace(j, origin=transform @ j.origin) if j.parent == root else j for j in joints]
    return parts, joints


def write_urdf(obj: ArticulatedObject, directory: str | os.PathLike, filename: str = "object.urdf") -> Path:
    """Write `obj` as `directory/filename` + `directory/meshes/<link>.obj` (part frames)."""
    directory = Path(directory)
    (directory / "meshes").mkdir(parents=True, exist_ok=True)
    geometry_of = {}
    for part in obj.parts:
        rel = f"meshes/{part.name}.obj"
        part.mesh.export(directory / rel)
        geometry_of[part.name] = yourdfpy.Geometry(mesh=yourdfpy.Mesh(filename=rel))
    links = []
    for name in obj.links:
        if name in geometry_of:
            g = geometry_of[name]
            links.append(yourdfpy.Link(name, visuals=[yourdfpy.Visual(name=name, geometry=g)],
                                       collisions=[yourdfpy.Collision(name=name, geometry=g)]))
        else:
            links.append(yourdfpy.Link(name))
    joints = []
    for j in obj.joints:
        limit = None
        if j.type in ("revolute", "prismatic"):
            limit = yourdfpy.Limit(effort=100.0, velocity=1.0, lower=j.lower, upper=j.upper)
        elif j.type == "continuous":
            limit = yourdfpy.Limit(effort=100.0, velocity=1.0)
        joints.append(yourdfpy.Joint(j.name, type=j.type, parent=j.parent, child=j.child,
                                     origin=j.origin,
                                     axis=None if j.type == "fixed" else np.asarray(j.axis), limit=limit))
    robot = yourdfpy.Robot(name=obj.name, links=links, joints=joints)
    path = directory / filename
    yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False).write_xml_file(str(path))
    return path
