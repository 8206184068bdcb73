"""URDF and plain-mesh loading: paths, primitives, axes, scale, placement."""

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial import cKDTree

from chairs_gen.errors import ObjectLoadError
from chairs_gen.objects import load_object
from conftest import write_urdf


def test_urdf_mesh_paths_relative_and_package(tmp_path):
    pkg = tmp_path / "my_chair"
    (pkg / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=(0.5, 0.5, 0.05)).export(pkg / "meshes" / "seat.obj")
    trimesh.creation.box(extents=(0.05, 0.5, 0.5)).export(pkg / "meshes" / "back.stl")
    urdf = write_urdf(pkg / "urdf" / "chair.urdf", """
    <link name="seat"><visual><geometry><mesh filename="package://my_chair/meshes/seat.obj"/></geometry></visual></link>
    <link name="legs"><visual><origin xyz="0 0 -0.225"/><geometry><cylinder radius="0.03" length="0.4"/></geometry></visual></link>
    <link name="backrest"><visual><origin xyz="-0.02 0 0.25"/><geometry><mesh filename="../meshes/back.stl"/></geometry></visual></link>
    <joint name="j_legs" type="fixed"><parent link="seat"/><child link="legs"/></joint>
    <joint name="recline" type="revolute"><parent link="seat"/><child link="backrest"/><origin xyz="-0.25 0 0"/>
      <axis xyz="0 -1 0"/><limit lower="0" upper="0.4" effort="1" velocity="1"/></joint>
    """)
    obj = load_object(urdf)
    assert obj.part_categories == ["chair_seat", "chair_base", "chair_back"]
    bounds = obj.bounds()
    assert bounds[0, 2] == pytest.approx(0.0, abs=1e-6)  # on the floor
    assert obj.seat_height() == pytest.approx(0.425 + 0.025, abs=1e-4)  # legs 0.4 below seat bottom
    assert obj.ground_link == "legs"


def test_mesh_axes_scale_and_placement(tmp_path):
    # a Y-up mesh in millimetres, taller (Y) than wide, deeper along Z: its front is +Z
    mesh = trimesh.creation.box(extents=(500.0, 900.0, 600.0))
    mesh.apply_translation([1000.0, 2000.0, 3000.0])
    mesh.export(tmp_path / "chair.ply")
    obj = load_object(tmp_path / "chair.ply", up_axis="y", front_axis="z", scale=0.001)
    low, high = obj.bounds()
    np.testing.assert_allclose(high - low, [0.6, 0.5, 0.9], atol=1e-6)  # front->X, left->Y, up->Z
    np.testing.assert_allclose(low[:2] + high[:2], [0, 0], atol=1e-6)  # centred
    assert low[2] == pytest.approx(0.0, abs=1e-9)  # on the floor
    assert obj.part_categories == ["other"] and obj.num_joints == 0


# canonical (x front, y left, z up) -> glTF's frame (+Y up, the front +Z): x_gltf = left, y = up, z = front
TO_GLTF = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [1, 0, 0, 0], [0, 0, 0, 1.0]])


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".glb", ".ply"])
def test_mesh_formats(tmp_path, suffix):
    mesh = trimesh.creation.cylinder(radius=0.25, height=0.45, sections=64)
    path = tmp_path / f"stool{suffix}"
    mesh.copy().apply_transform(TO_GLTF if suffix == ".glb" else np.eye(4)).export(path)
    obj = load_object(path)
    assert obj.seat_height() == pytest.approx(0.45, abs=1e-4)
    inside = torch.tensor([[[0.0, 0.0, 0.2]]])
    assert float(obj.sdf(inside, obj.default_state)) == pytest.approx(-0.2, abs=3e-3)


def test_object_folder_reads_metadata(tmp_path):
    from chairs_gen.objects.procedural import generate_object, write_object

    folder = write_object(generate_object("bench", 1), tmp_path)
    obj = load_object(folder)
    assert obj.family == "bench" and obj.metadata["dimensions"]["seat_width"] > 0.8
    assert obj.info()["family"] == "bench"


def chair_urdf(directory, to_file):
    """A seat, legs and a reclining back, written in the coordinates `to_file` maps canonical
    vectors (x front, y left, z up) to: the same chair in another file convention."""
    directory.mkdir()

    def xyz(v):
        return " ".join(f"{c:g}" for c in to_file(np.asarray(v, float)))

    def size(v):
        return xyz(v).replace("-", "")

    trimesh.creation.box(extents=np.abs(to_file(np.array([0.05, 0.5, 0.5])))).export(directory / "back.obj")
    return write_urdf(directory / "chair.urdf", f"""
    <link name="seat"><visual><geometry><box size="{size([0.5, 0.5, 0.05])}"/></geometry></visual></link>
    <link name="legs"><visual><origin xyz="{xyz([0, 0, -0.225])}"/><geometry><box size="{size([0.06, 0.06, 0.4])}"/></geometry></visual></link>
    <link name="backrest"><visual><origin xyz="{xyz([-0.02, 0, 0.25])}"/><geometry><mesh filename="back.obj"/></geometry></visual></link>
    <joint name="j_legs" type="fixed"><parent link="seat"/><child link="legs"/></joint>
    <joint name="recline" type="revolute"><parent link="seat"/><child link="backrest"/><origin xyz="{xyz([-0.25, 0, 0])}"/>
      <axis xyz="{xyz([0, -1, 0])}"/><limit lower="0" upper="0.4" effort="1" velocity="1"/></joint>
    """)


def assert_same_geometry(a, b, state):
    """Each part's mesh, posed at `state`, has the same vertices (in any order) in `a` as in `b`."""
    for mesh_a, mesh_b in zip(a.posed_meshes(state), b.posed_meshes(state)):
        a_to_b, b_to_a = cKDTree(mesh_b.vertices).query(mesh_a.vertices)[0], cKDTree(mesh_a.vertices).query(mesh_b.vertices)[0]
        assert a_to_b.max() < 1e-5 and b_to_a.max() < 1e-5


def test_urdf_axes_turn_another_convention_into_the_canonical_frame(tmp_path):
    """A Y-up URDF whose sitter faces +Z (x_file = left, y_file = up, z_file = front), loaded with
    --up-axis y --front-axis z, is the Z-up chair at every state; loaded as it is, it lies on its side."""
    canonical = load_object(chair_urdf(tmp_path / "z_up", lambda v: v))
    y_up_path = chair_urdf(tmp_path / "y_up", lambda v: v[[1, 2, 0]])
    y_up = load_object(y_up_path, up_axis="y", front_axis="z")
    for recline in (0.0, 0.4):
        assert_same_geometry(y_up, canonical, canonical.state({"recline": recline}))
    assert y_up.seat_height() == pytest.approx(0.45, abs=1e-4)
    (low, high), (sideways_low, sideways_high) = canonical.bounds(), load_object(y_up_path).bounds()
    assert sideways_high[2] - sideways_low[2] == pytest.approx(high[0] - low[0], abs=1e-5)  # its depth stands up


def test_urdf_front_found_from_the_back(tmp_path):
    """The chair written facing -Y: by default it loads as written, with a warning naming the axis
    it faces; --front-axis auto turns it into the canonical chair at every state."""
    canonical = load_object(chair_urdf(tmp_path / "x", lambda v: v))
    facing_minus_y = chair_urdf(tmp_path / "minus_y", lambda v: np.array([v[1], -v[0], v[2]]))
    with pytest.warns(UserWarning, match=r"faces -y, not \+x; --front-axis auto"):
        as_written = load_object(facing_minus_y)
    assert not np.allclose(as_written.bounds(), canonical.bounds(), atol=1e-3)
    turned = load_object(facing_minus_y, front_axis="auto")
    for recline in (0.0, 0.4):
        assert_same_geometry(turned, canonical, canonical.state({"recline": recline}))


def test_mesh_front_found_from_the_back(tmp_path, recwarn):
    from chairs_gen.objects.procedural import generate_object

    mesh = generate_object("armchair", 0).posed_mesh()
    mesh.export(tmp_path / "front_x.obj")
    mesh.copy().apply_transform(TO_GLTF).export(tmp_path / "y_up_front_z.obj")  # facing +Z in a Y-up file
    reference = load_object(tmp_path / "front_x.obj")
    assert not recwarn.list  # facing +X: nothing to say
    with pytest.warns(UserWarning, match=r"faces \+z, not \+x"):
        load_object(tmp_path / "y_up_front_z.obj", up_axis="y")
    turned = load_object(tmp_path / "y_up_front_z.obj", up_axis="y", front_axis="auto")
    np.testing.assert_allclose(turned.bounds(), reference.bounds(), atol=1e-6)
    # the same labels on the same faces (an edge of exactly the split length, rounded another way
    # after the turn, subdivides a few faces differently)
    same_face = np.abs(turned.parts[0].mesh.triangles_center - reference.parts[0].mesh.triangles_center).max(1) < 1e-9
    assert same_face.mean() > 0.98
    np.testing.assert_array_equal(turned.parts[0].face_labels[same_face], reference.parts[0].face_labels[same_face])


def test_gltf_is_read_in_its_own_convention(tmp_path, recwarn):
    """glTF is +Y up with the front +Z: a chair written so loads upright and facing +X, as the
    same chair in an OBJ in the canonical frame; `--up-axis z --front-axis x` reads one written Z up."""
    from chairs_gen.objects.procedural import generate_object

    mesh = generate_object("dining_chair", 1).posed_mesh()
    mesh.export(tmp_path / "chair.obj")
    mesh.copy().apply_transform(TO_GLTF).export(tmp_path / "chair.glb")
    mesh.export(tmp_path / "z_up.glb")
    reference = load_object(tmp_path / "chair.obj")
    for loaded in (load_object(tmp_path / "chair.glb"), load_object(tmp_path / "z_up.glb", up_axis="z", front_axis="x")):
        np.testing.assert_allclose(loaded.bounds(), reference.bounds(), atol=1e-5)
        assert loaded.seat_height() == pytest.approx(reference.seat_height(), abs=1e-4)
        assert loaded.info()["parts"][0]["labels"] == pytest.approx(reference.info()["parts"][0]["labels"], abs=0.01)
    assert not [w for w in recwarn.list if "faces" in str(w.message)]


def test_a_partnet_mobility_folder_loads_its_mobility_urdf(tmp_path):
    """PartNet-Mobility's folder holds mobility.urdf (and derived URDFs beside it) and semantics.txt."""
    folder = tmp_path / "40067"
    urdf = chair_urdf(folder, lambda v: v)
    urdf.rename(folder / "mobility.urdf")
    (folder / "mobility_vhacd.urdf").write_text((folder / "mobility.urdf").read_text().replace("backrest", "link_9"))
    (folder / "semantics.txt").write_text("seat static seat\nlegs static leg\nbackrest hinge back\n")
    obj = load_object(folder)
    assert obj.source == str(folder / "mobility.urdf")
    assert obj.part_categories == ["chair_seat", "chair_base", "chair_back"]
    (folder / "mobility.urdf").unlink()
    (folder / "other.urdf").write_text((folder / "mobility_vhacd.urdf").read_text())
    with pytest.raises(ObjectLoadError, match="found 2: mobility_vhacd.urdf, other.urdf; give one"):
        load_object(folder)


def test_canonical_from_source_maps_the_file_onto_the_loaded_object(tmp_path):
    """A chair in millimetres, Y up, facing +Z, off its origin: `canonical_from_source` takes the
    file's own vertices onto the canonical chair they were written from, its origin under the seat
    (the generator's), so its inverse takes the bodies back into the file's frame."""
    from chairs_gen.objects.procedural import generate_object

    canonical = generate_object("armchair", 0).posed_mesh()
    in_file = canonical.vertices @ TO_GLTF[:3, :3].T * 1000.0 + [1000.0, 2000.0, 3000.0]
    trimesh.Trimesh(in_file, canonical.faces, process=False).export(tmp_path / "chair.ply")
    obj = load_object(tmp_path / "chair.ply", up_axis="y", front_axis="z", scale=0.001)
    to_canonical = obj.canonical_from_source()
    mapped = in_file @ to_canonical[:3, :3].T + to_canonical[:3, 3]
    np.testing.assert_allclose(mapped, canonical.vertices, atol=1e-6)
    np.testing.assert_allclose(obj.info()["canonical_from_source"], to_canonical, atol=1e-8)


def test_canonical_from_source_of_a_urdf_follows_its_root(tmp_path):
    """A Y-up URDF: the map takes its root link's (the seat's) own coordinates onto the seat as
    posed, at every state."""
    y_up = load_object(chair_urdf(tmp_path / "y_up", lambda v: v[[1, 2, 0]]), up_axis="y", front_axis="z")
    seat_in_file = trimesh.creation.box(extents=[0.5, 0.05, 0.5]).vertices  # x_file left, y_file up, z_file front
    for recline in (0.0, 0.4):
        state = y_up.state({"recline": recline})
        to_canonical = y_up.canonical_from_source(state)
        posed_seat = y_up.posed_meshes(state)[y_up.part_names.index("seat")].vertices
        mapped = seat_in_file @ to_canonical[:3, :3].T + to_canonical[:3, 3]
        assert cKDTree(posed_seat).query(mapped)[0].max() < 1e-6
