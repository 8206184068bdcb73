"""Part categories guessed from a plain mesh's geometry (`objects.part_labels`, `load_mesh_object`)."""

import json

import numpy as np
import pytest
import trimesh

from chairs_gen.errors import ObjectLoadError
from chairs_gen.objects import load_object
from chairs_gen.objects.categories import CATEGORIES, CATEGORY_INDEX
from chairs_gen.objects.mesh import load_mesh_object
from chairs_gen.objects.part_labels import LABEL_EDGE, chair_part_labels, seat_front
from chairs_gen.objects.procedural import generate_object

SEAT_TOP = 0.47
# the box chair's boxes touch (the back stands on the seat): merged, their shared corners are not watertight
pytestmark = pytest.mark.filterwarnings("ignore:.*not watertight")


def box(low, high) -> trimesh.Trimesh:
    low, high = np.asarray(low, float), np.asarray(high, float)
    mesh = trimesh.creation.box(extents=high - low)
    mesh.apply_translation((low + high) / 2)
    return mesh


def box_chair() -> trimesh.Trimesh:
    """Seat 44 x 44 cm with its top at 47 cm, a back to 1.15 m at the rear (-X), arms on both
    sides (+Y is the sitter's left), four legs: the canonical frame, on the floor, centred."""
    parts = [box([-0.22, -0.22, 0.42], [0.22, 0.22, SEAT_TOP]),
             box([-0.22, -0.22, SEAT_TOP], [-0.17, 0.22, 1.15]),
             box([-0.17, 0.22, 0.42], [0.20, 0.27, 0.67]),
             box([-0.17, -0.27, 0.42], [0.20, -0.22, 0.67])]
    parts += [box([x - 0.02, y - 0.02, 0.0], [x + 0.02, y + 0.02, 0.42]) for x in (-0.19, 0.19) for y in (-0.19, 0.19)]
    return trimesh.util.concatenate(parts)


@pytest.fixture(scope="module")
def box_chair_object(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "box_chair.obj"
    box_chair().export(path)
    return load_object(path)


def area_share(mesh, labels, region, category) -> float:
    """The share of the area of the faces in `region` (F,) that is labelled `category`."""
    areas = mesh.area_faces
    assert region.sum() > 0
    return float(areas[region & (labels == CATEGORY_INDEX[category])].sum() / areas[region].sum())


def test_box_chair_regions_get_their_categories(box_chair_object):
    part = box_chair_object.parts[0]
    mesh, labels = part.mesh, part.face_labels
    centres, normals = mesh.triangles_center, mesh.face_normals
    x, y, z = centres.T
    seat_top = (normals[:, 2] > 0.9) & (np.abs(z - SEAT_TOP) < 0.005) & (x > -0.17) & (np.abs(y) < 0.22)
    assert area_share(mesh, labels, seat_top, "chair_seat") == 1.0
    assert area_share(mesh, labels, z < 0.40, "chair_base") == 1.0  # the legs
    back_front = (normals[:, 0] > 0.9) & (np.abs(x + 0.17) < 0.005) & (z > 0.7) & (z < 1.0)
    assert area_share(mesh, labels, back_front, "chair_back") == 1.0
    assert area_share(mesh, labels, (x < -0.17) & (z > 1.1), "chair_head") == 1.0  # 60 cm over the seat
    # the arms, but for the 2 cm next to the seat's edge (the footprint's tolerance)
    assert area_share(mesh, labels, (y > 0.24) & (z > 0.5) & (x > -0.15), "chair_arm_left") == 1.0
    assert area_share(mesh, labels, (y < -0.24) & (z > 0.5) & (x > -0.15), "chair_arm_right") == 1.0
    # what touches the seat: the legs' tops under it are the base's, the back's bottom on it the back's
    leg_tops = (normals[:, 2] > 0.9) & (np.abs(z - 0.42) < 0.005) & (np.abs(np.abs(x) - 0.19) < 0.02)
    assert area_share(mesh, labels, leg_tops, "chair_base") == 1.0
    back_bottom = (normals[:, 2] < -0.9) & (np.abs(z - SEAT_TOP) < 0.005) & (x < -0.17)
    assert area_share(mesh, labels, back_bottom, "chair_back") == 1.0


def test_a_cushion_on_a_pan_is_all_seat():
    """A stool: a 6 cm cushion on a 3 cm pan 2 cm narrower each side, on a column and a foot."""
    parts = [box([-0.2, -0.2, 0.45], [0.2, 0.2, 0.51]), box([-0.18, -0.18, 0.42], [0.18, 0.18, 0.45]),
             box([-0.03, -0.03, 0.0], [0.03, 0.03, 0.42]), box([-0.25, -0.25, 0.0], [0.25, 0.25, 0.02])]
    stool = trimesh.util.concatenate(parts)
    stool = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(stool.vertices, stool.faces, max_edge=LABEL_EDGE))
    labels = chair_part_labels(stool.triangles_center, stool.face_normals, stool.area_faces)
    (x, _, z), up = stool.triangles_center.T, stool.face_normals[:, 2] > 0.9
    assert area_share(stool, labels, z > 0.415, "chair_seat") > 0.99  # the cushion, the pan's sides and bottom
    assert area_share(stool, labels, z < 0.40, "chair_base") == 1.0  # the column and the foot
    column_top = up & (np.abs(z - 0.42) < 0.005) & (np.abs(x) < 0.03)  # hidden under the pan
    assert area_share(stool, labels, column_top, "chair_base") == 1.0


def test_mirroring_left_and_right_swaps_the_arms_only(box_chair_object):
    mesh = box_chair_object.parts[0].mesh
    mirror = np.array([1.0, -1.0, 1.0])
    labels = chair_part_labels(mesh.triangles_center, mesh.face_normals, mesh.area_faces)
    mirrored = chair_part_labels(mesh.triangles_center * mirror, mesh.face_normals * mirror, mesh.area_faces)
    left, right = CATEGORY_INDEX["chair_arm_left"], CATEGORY_INDEX["chair_arm_right"]
    swapped = np.where(labels == left, right, np.where(labels == right, left, labels))
    assert (labels == left).sum() > 0 and (labels == right).sum() > 0
    np.testing.assert_array_equal(mirrored, swapped)


def test_nothing_to_sit_on_stays_other():
    column = box([-0.05, -0.05, 0.0], [0.05, 0.05, 1.3])  # its top above any seat
    labels = chair_part_labels(column.triangles_center, column.face_normals, column.area_faces)
    assert (labels == CATEGORY_INDEX["other"]).all()


def test_labels_split_faces_without_changing_the_surface(box_chair_object, tmp_path):
    mesh = box_chair_object.parts[0].mesh
    original = box_chair()
    assert mesh.area == pytest.approx(original.area, rel=1e-9)
    assert mesh.volume == pytest.approx(original.volume, rel=1e-9)
    assert mesh.edges_unique_length.max() <= LABEL_EDGE + 1e-9
    path = tmp_path / "box_chair.obj"
    original.export(path)
    unlabelled = load_mesh_object(path, part_labels=False)
    assert unlabelled.parts[0].face_labels is None
    assert mesh.is_watertight == unlabelled.parts[0].mesh.is_watertight
    _, _, labels, _ = unlabelled.part_frame_surface_points(512, seed=0)
    assert (labels == CATEGORY_INDEX["other"]).all()
    _, _, labels, _ = box_chair_object.part_frame_surface_points(512, seed=0)
    assert {CATEGORIES[i] for i in labels.tolist()} >= {"chair_seat", "chair_back", "chair_base", "chair_arm_left"}


FAMILIES = ("dining_chair", "armchair", "office_chair", "recliner", "sofa", "stool", "bar_stool", "bench",
            "rocking_chair", "lounge_chair")


def test_procedural_objects_labels_are_mostly_recovered_from_geometry():
    """The generator's own part labels are the reference: the geometry alone recovers most of them."""
    agreement, seat_recall = {}, {}
    for family in FAMILIES:
        obj = generate_object(family, seed=0)
        sample = obj.surface_points(obj.default_state[None], n=2048)
        truth = sample.labels.numpy()
        guess = chair_part_labels(sample.points[0].numpy(), sample.normals[0].numpy(), np.ones(len(truth)))
        agreement[family] = (guess == truth).mean()
        seat = truth == CATEGORY_INDEX["chair_seat"]
        seat_recall[family] = (guess[seat] == truth[seat]).mean()
    assert np.mean(list(agreement.values())) > 0.92, agreement
    assert min(agreement.values()) > 0.75, agreement  # the recliner's folded footrest is read as its base
    assert min(seat_recall.values()) > 0.95, seat_recall


def test_objects_info_reports_the_labels_and_the_option_turns_them_off(tmp_path):
    from conftest import run_cli

    path = tmp_path / "box_chair.obj"
    box_chair().export(path)
    labelled = run_cli("objects", "info", str(path), "--json")
    assert labelled.returncode == 0, labelled.stderr
    shares = json.loads(labelled.stdout)["parts"][0]["labels"]
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-3)
    assert shares["chair_seat"] > 0.15 and shares["chair_back"] > 0.15 and shares["chair_base"] > 0.1
    unlabelled = run_cli("objects", "info", str(path), "--json", "--no-part-labels")
    assert unlabelled.returncode == 0, unlabelled.stderr
    assert "labels" not in json.loads(unlabelled.stdout)["parts"][0]


URDF = """<robot name="box_chair">
  <link name="link_0"><visual><geometry><mesh filename="frame.obj"/></geometry></visual></link>
  <link name="{back}"><visual><geometry><mesh filename="back.obj"/></geometry></visual></link>
  <joint name="recline" type="revolute"><parent link="link_0"/><child link="{back}"/>
    <origin xyz="-0.2 0 0.47"/><axis xyz="0 -1 0"/><limit lower="0" upper="0.4" effort="1" velocity="1"/></joint>
</robot>
"""


def write_box_chair_urdf(directory, back_link: str):
    """The box chair as a URDF: the seat, arms and legs as `link_0`, the back as `back_link`
    (its mesh in its own frame, at the recline joint) reclining about -Y."""
    parts = box_chair().split(only_watertight=False)
    back = [p for p in parts if p.bounds[1, 2] > 1.0]
    frame = [p for p in parts if p.bounds[1, 2] <= 1.0]
    assert len(back) == 1
    back = back[0].copy()
    back.apply_translation([0.2, 0.0, -SEAT_TOP])
    back.export(directory / "back.obj")
    trimesh.util.concatenate(frame).export(directory / "frame.obj")
    path = directory / "chair.urdf"
    path.write_text(URDF.format(back=back_link))
    return path


def test_urdf_links_without_part_names_are_labelled_from_geometry(tmp_path):
    obj = load_object(write_box_chair_urdf(tmp_path, "link_1"))
    assert obj.part_categories == ["other", "other"]
    frame, back = obj.parts
    z = back.mesh.triangles_center[:, 2]  # the back's frame is at the seat's top: heights over the seat
    assert area_share(back.mesh, back.face_labels, (z > 0.08) & (z < 0.58), "chair_back") == 1.0
    assert area_share(back.mesh, back.face_labels, z > 0.62, "chair_head") == 1.0  # 60 cm over the seat
    x, y, z = frame.mesh.triangles_center.T
    seat_top = (frame.mesh.face_normals[:, 2] > 0.9) & (np.abs(z - SEAT_TOP) < 0.005) & (x > -0.15)
    assert area_share(frame.mesh, frame.face_labels, seat_top, "chair_seat") == 1.0
    # the labels belong to the faces: reclined, the back's points keep theirs
    _, _, labels, part_index = obj.part_frame_surface_points(1024, seed=0)
    reclined = obj.surface_points(obj.state({"recline": 0.4}), n=1024)
    assert (reclined.labels == labels).all()
    assert (labels[part_index == 1] == CATEGORY_INDEX["chair_back"]).float().mean() > 0.7


def test_urdf_links_with_part_names_keep_them(tmp_path):
    # a backrest but no seat named: the backrest keeps its name, the unnamed frame is labelled
    obj = load_object(write_box_chair_urdf(tmp_path, "backrest"))
    assert obj.part_categories == ["other", "chair_back"]
    frame, back = obj.parts
    assert back.face_labels is None
    x, _, z = frame.mesh.triangles_center.T
    seat_top = (frame.mesh.face_normals[:, 2] > 0.9) & (np.abs(z - SEAT_TOP) < 0.005) & (x > -0.15)
    assert area_share(frame.mesh, frame.face_labels, seat_top, "chair_seat") == 1.0
    unlabelled = load_object(write_box_chair_urdf(tmp_path, "link_1"), part_labels=False)
    assert all(p.face_labels is None for p in unlabelled.parts)


def test_urdf_with_a_seat_named_is_not_relabelled(tmp_path):
    path = write_box_chair_urdf(tmp_path, "link_1")
    path.write_text(path.read_text().replace('"link_0"', '"seat"'))
    obj = load_object(path)
    assert obj.part_categories == ["chair_seat", "other"]
    assert all(p.face_labels is None for p in obj.parts)


def test_a_single_base_link_is_labelled_from_geometry(tmp_path, box_chair_object):
    """`base_link` is what URDFs call their root link, not a chair's base: a chair written as one
    link of that name is labelled as the same mesh loaded alone; a column with nothing to sit on
    stays a base."""
    box_chair().export(tmp_path / "chair.obj")
    (tmp_path / "chair.urdf").write_text('<robot name="chair"><link name="base_link"><visual><geometry>'
                                         '<mesh filename="chair.obj"/></geometry></visual></link></robot>')
    part = load_object(tmp_path / "chair.urdf").parts[0]
    assert part.category == "chair_base"
    assert np.array_equal(part.face_labels, box_chair_object.parts[0].face_labels)
    x, _, z = part.mesh.triangles_center.T
    seat_top = (part.mesh.face_normals[:, 2] > 0.9) & (np.abs(z - SEAT_TOP) < 0.005) & (x > -0.15)
    assert area_share(part.mesh, part.face_labels, seat_top, "chair_seat") == 1.0
    box([-0.1, -0.1, 0.0], [0.1, 0.1, 1.5]).export(tmp_path / "chair.obj")
    column = load_object(tmp_path / "chair.urdf").parts[0]
    assert (column.face_labels == CATEGORY_INDEX["chair_base"]).all()


def test_partnet_mobility_semantics_name_the_parts(tmp_path):
    """PartNet-Mobility names links `link_N` and their parts in `semantics.txt` beside the URDF."""
    path = write_box_chair_urdf(tmp_path, "link_1")
    (tmp_path / "semantics.txt").write_text("link_0 static seat\nlink_1 hinge back\n")
    obj = load_object(path)
    assert obj.part_categories == ["chair_seat", "chair_back"]
    assert all(p.face_labels is None for p in obj.parts)
    # a label that names no CHAIRS part leaves the link's own name to decide, and then the geometry
    (tmp_path / "semantics.txt").write_text("link_0 static knob\nlink_1 hinge back\n")
    frame, back = load_object(path).parts
    assert (frame.category, back.category) == ("other", "chair_back") and frame.face_labels is not None
    (tmp_path / "semantics.txt").write_text("link_0\n")
    with pytest.raises(ObjectLoadError, match=r"semantics.txt:1: expected"):
        load_object(path)


@pytest.mark.parametrize("quarter_turns", [0, 1, 2, 3])
def test_the_seat_faces_away_from_its_back(quarter_turns):
    """The box chair turned about +Z faces where its +X went; a bare seat shows no front."""
    turn = trimesh.transformations.rotation_matrix(quarter_turns * np.pi / 2, [0, 0, 1])
    chair = box_chair().apply_transform(turn)
    front = seat_front(chair.triangles_center, chair.face_normals, chair.area_faces)
    np.testing.assert_allclose(front, turn[:3, 0], atol=1e-9)
    stool = box([-0.2, -0.2, 0.0], [0.2, 0.2, 0.45]).apply_transform(turn)
    assert seat_front(stool.triangles_center, stool.face_normals, stool.area_faces) is None


def test_procedural_objects_fronts_are_found_from_their_backs():
    for family in ("armchair", "bar_stool", "bench", "dining_chair", "lounge_chair", "office_chair", "recliner",
                   "rocking_chair", "sofa", "stool"):
        for seed in (0, 4):
            obj = generate_object(family, seed)
            mesh = obj.posed_mesh()
            front = seat_front(mesh.triangles_center, mesh.face_normals, mesh.area_faces)
            if "chair_back" in obj.part_categories:
                np.testing.assert_allclose(front, [1.0, 0.0, 0.0], err_msg=f"{family} {seed}")
            else:
                assert front is None, f"{family} {seed}"


@pytest.mark.parametrize("family", ["armchair", "lounge_chair", "recliner", "sofa", "office_chair", "dining_chair"])
def test_a_meshs_origin_goes_under_its_seat(tmp_path, family):
    """The generator puts the origin under the seat's centre (the canonical frame's rule); a mesh of
    its object, moved anywhere, loads back onto it, not onto the centre of its footprint, which the
    back and the arms pull 1-5 cm off it."""
    obj = generate_object(family, seed=0)
    mesh = obj.posed_mesh()
    mesh.apply_translation([0.7, -0.4, 0.0])
    mesh.export(tmp_path / "chair.obj")
    loaded = load_mesh_object(tmp_path / "chair.obj")
    np.testing.assert_allclose(loaded.bounds(), obj.bounds(), atol=2e-3)


def test_a_urdf_naming_no_seat_moves_its_origin_under_the_seat(tmp_path):
    """A chair written as one `base_link` with its root 40 cm behind and beside the seat loads with
    the origin under the seat, as a mesh; a URDF that names its seat keeps its own frame."""
    obj = generate_object("armchair", seed=0)
    mesh = obj.posed_mesh()
    mesh.apply_translation([0.4, 0.4, 0.0])
    mesh.export(tmp_path / "chair.obj")
    (tmp_path / "chair.urdf").write_text('<robot name="chair"><link name="base_link"><visual><geometry>'
                                         '<mesh filename="chair.obj"/></geometry></visual></link></robot>')
    np.testing.assert_allclose(load_object(tmp_path / "chair.urdf").bounds(), obj.bounds(), atol=2e-3)
    (tmp_path / "seat.urdf").write_text('<robot name="chair"><link name="seat"><visual><geometry>'
                                        '<mesh filename="chair.obj"/></geometry></visual></link></robot>')
    named = load_object(tmp_path / "seat.urdf")
    np.testing.assert_allclose(named.bounds()[:, :2], obj.bounds()[:, :2] + 0.4, atol=1e-6)


def test_a_mesh_with_nothing_to_sit_on_is_centred_on_its_footprint(tmp_path):
    trimesh.creation.box(extents=(0.3, 0.2, 0.1)).apply_translation([2.0, 1.0, 0.05]).export(tmp_path / "brick.obj")
    low, high = load_mesh_object(tmp_path / "brick.obj").bounds()
    np.testing.assert_allclose(low[:2] + high[:2], [0, 0], atol=1e-6)
