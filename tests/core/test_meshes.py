"""The mesh reader: what each file format means, checked on small hand-written files.

The DAE rules (node transforms applied, ``<unit meter>`` applied, ``<up_axis>``
ignored) are RViz's; the expected coordinates are computed here by hand.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import bvh_numbers, numbers_disagree, trimesh_reference

from varplan_pin.core import meshes
from varplan_pin.core.errors import InputError
from varplan_pin.core.meshes import (
    MeshStats,
    bvh_arrays,
    clear_mesh_cache,
    coal_error_text,
    coal_loader_disagreement,
    mesh_cache_counts,
    mesh_stats,
    read_mesh,
)

# A tetrahedron with outward-facing triangles: area 1.5 + sqrt(3)/2, volume 1/6.
TETRA = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
TETRA_FACES = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
TETRA_AREA = 1.5 + np.sqrt(3.0) / 2.0
TETRA_VOLUME = 1.0 / 6.0

# A unit cube [0, 1]^3: 8 corners, 6 quads (outward).
CUBE = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
CUBE_QUADS = [
    [0, 1, 3, 2],  # x = 0
    [4, 6, 7, 5],  # x = 1
    [0, 4, 5, 1],  # y = 0
    [2, 3, 7, 6],  # y = 1
    [0, 2, 6, 4],  # z = 0
    [1, 5, 7, 3],  # z = 1
]


def collada(body: str, scene: str, asset: str = "", library_nodes: str = "") -> str:
    """A COLLADA 1.4.1 document: the tetrahedron's geometry ``body``, a scene of ``scene`` nodes."""
    positions = " ".join(str(v) for v in TETRA.reshape(-1))
    return f"""<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset>{asset}</asset>
  <library_geometries><geometry id="tetra"><mesh>
    <source id="p"><float_array id="pa" count="12">{positions}</float_array>
      <technique_common><accessor source="#pa" count="4" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
    {body}
  </mesh></geometry></library_geometries>
  {library_nodes}
  <library_visual_scenes><visual_scene id="scene">{scene}</visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"""


ALL_TRIANGLES = (
    '<triangles count="4"><input semantic="VERTEX" source="#v" offset="0"/>'
    f"<p>{' '.join(str(i) for f in TETRA_FACES for i in f)}</p></triangles>"
)
# Two primitives with two materials (as iCub's collision head has): a triangle
# list and a polygon list, two faces each.
TWO_MATERIALS = (
    '<triangles material="red" count="2"><input semantic="VERTEX" source="#v" offset="0"/>'
    "<p>0 2 1 0 1 3</p></triangles>"
    '<polylist material="blue" count="2"><input semantic="VERTEX" source="#v" offset="0"/>'
    "<vcount>3 3</vcount><p>0 3 2 1 2 3</p></polylist>"
    '<lines count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>0 1</p></lines>'
)
INSTANCE = '<instance_geometry url="#tetra"/>'


def write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return path


def rotation_z(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def assert_vertices(reading, expected: np.ndarray) -> None:
    """The reading holds exactly the points ``expected`` (in any order), to float32 precision."""
    got = np.array(sorted(map(tuple, np.round(reading.vertices, 5))))
    want = np.array(sorted(map(tuple, np.round(expected, 5))))
    np.testing.assert_allclose(got, want, atol=1e-5)


# ----------------------------------------------------------------------- DAE
def test_a_dae_with_two_materials_reads_every_triangle(tmp_path):
    path = write(tmp_path, "two.dae", collada(TWO_MATERIALS, f'<node id="n">{INSTANCE}</node>'))
    reading = read_mesh(path)
    assert reading.stats.triangles == 4 and reading.stats.vertices == 4
    assert reading.stats.area == pytest.approx(TETRA_AREA, rel=1e-6)
    assert reading.stats.volume == pytest.approx(TETRA_VOLUME, rel=1e-6)
    assert_vertices(reading, TETRA)


def test_dae_node_transforms_compose_in_document_order(tmp_path):
    # COLLADA: a node's transforms apply right to left (the last to the point first).
    scene = (
        '<node id="outer"><matrix>1 0 0 10  0 1 0 0  0 0 1 0  0 0 0 1</matrix>'
        '<node id="inner"><translate>1 2 3</translate><rotate>0 0 1 90</rotate>'
        f"<scale>2 3 4</scale>{INSTANCE}</node></node>"
    )
    reading = read_mesh(write(tmp_path, "nodes.dae", collada(ALL_TRIANGLES, scene)))
    expected = (rotation_z(90.0) @ (TETRA * [2.0, 3.0, 4.0]).T).T + [1.0 + 10.0, 2.0, 3.0]
    assert_vertices(reading, expected)
    assert reading.stats.volume == pytest.approx(TETRA_VOLUME * 24.0, rel=1e-5)


def test_dae_instance_nodes_are_followed(tmp_path):
    library = f'<library_nodes><node id="part">{INSTANCE}</node></library_nodes>'
    scene = (
        '<node id="a"><translate>0 0 5</translate><instance_node url="#part"/></node>'
        '<node id="b"><instance_node url="#part"/></node>'
    )
    reading = read_mesh(write(tmp_path, "inst.dae", collada(ALL_TRIANGLES, scene, "", library)))
    assert reading.stats.triangles == 8
    assert_vertices(reading, np.vstack([TETRA, TETRA + [0.0, 0.0, 5.0]]))


@pytest.mark.parametrize("up", [None, "Z_UP", "Y_UP", "X_UP"])
def test_dae_up_axis_is_ignored(tmp_path, up):
    asset = f"<up_axis>{up}</up_axis>" if up else ""
    scene = f'<node id="n"><translate>0 1 2</translate>{INSTANCE}</node>'
    reading = read_mesh(write(tmp_path, "up.dae", collada(ALL_TRIANGLES, scene, asset)))
    assert_vertices(reading, TETRA + [0.0, 1.0, 2.0])


def test_dae_unit_scales_every_coordinate_translations_included(tmp_path):
    asset = '<unit meter="0.001" name="millimetre"/><up_axis>Y_UP</up_axis>'
    scene = f'<node id="n"><translate>1000 0 0</translate>{INSTANCE}</node>'
    reading = read_mesh(write(tmp_path, "mm.dae", collada(ALL_TRIANGLES, scene, asset)), (2, 2, 2))
    assert reading.unit == pytest.approx(0.001)
    # Unit then scale: (M v) * 0.001 * 2.
    assert_vertices(reading, (TETRA + [1000.0, 0.0, 0.0]) * 0.002)


def test_dae_reading_agrees_with_trimesh(tmp_path):
    scene = (
        f'<node id="a"><rotate>1 1 0 33</rotate>{INSTANCE}</node>'
        f'<node id="b"><translate>3 0 0</translate>{INSTANCE}</node>'
    )
    path = write(tmp_path, "agree.dae", collada(TWO_MATERIALS, scene))
    ours = bvh_numbers(read_mesh(path, (1.0, 2.0, 0.5)).bvh)
    assert numbers_disagree(ours, trimesh_reference(path, (1.0, 2.0, 0.5))) == []


def test_a_dae_with_a_broken_reference_is_refused(tmp_path):
    scene = '<node id="n"><instance_geometry url="#nothing"/></node>'
    path = write(tmp_path, "broken.dae", collada(ALL_TRIANGLES, scene))
    with pytest.raises(InputError, match="broken.dae"):
        read_mesh(path)


# ------------------------------------------------------------ OBJ, STL, ...
def cube_obj() -> str:
    """The cube as one object whose every face has its own material (as Panda's link6 has)."""
    lines = ["mtllib missing.mtl", "o cube"] + [f"v {x} {y} {z}" for x, y, z in CUBE]
    for i, quad in enumerate(CUBE_QUADS):
        lines += [f"usemtl material{i}", "f " + " ".join(str(k + 1) for k in quad)]
    return "\n".join(lines) + "\n"


def cube_stl(extra_degenerate: bool = True) -> str:
    facets = []
    for a, b, c, d in CUBE_QUADS:
        facets += [(a, b, c), (a, c, d)]
    if extra_degenerate:
        facets.append((0, 1, 1))
    text = ["solid cube"]
    for tri in facets:
        text.append(" facet normal 0 0 0\n  outer loop")
        text += [f"   vertex {x} {y} {z}" for x, y, z in CUBE[list(tri)]]
        text.append("  endloop\n endfacet")
    return "\n".join(text + ["endsolid cube"]) + "\n"


def test_an_obj_with_a_material_per_face_reads_the_cube(tmp_path):
    reading = read_mesh(write(tmp_path, "cube.obj", cube_obj()))
    assert (reading.stats.triangles, reading.stats.vertices) == (12, 8)
    assert reading.stats.area == pytest.approx(6.0)
    assert reading.stats.volume == pytest.approx(1.0)
    assert reading.stats.lower == (0.0, 0.0, 0.0) and reading.stats.upper == (1.0, 1.0, 1.0)


def test_an_ascii_stl_merges_repeated_corners_and_keeps_degenerate_triangles(tmp_path):
    reading = read_mesh(write(tmp_path, "cube.stl", cube_stl()))
    assert (reading.stats.triangles, reading.stats.vertices) == (13, 8)
    assert reading.stats.area == pytest.approx(6.0)
    assert reading.stats.volume == pytest.approx(1.0)


@pytest.mark.parametrize("scale", [(1.0, 2.0, 3.0), (-1.0, 2.0, 1.0), (-1.0, -1.0, -1.0)])
def test_scale_multiplies_coordinates_and_a_mirror_keeps_faces_outward(tmp_path, scale):
    reading = read_mesh(write(tmp_path, "cube.obj", cube_obj()), scale)
    corners = CUBE * scale
    np.testing.assert_allclose(reading.stats.lower, corners.min(axis=0))
    np.testing.assert_allclose(reading.stats.upper, corners.max(axis=0))
    # Outward faces after a mirror: the enclosed volume stays positive.
    assert reading.stats.volume == pytest.approx(abs(np.prod(scale)))
    ours = bvh_numbers(reading.bvh)
    assert numbers_disagree(ours, trimesh_reference(tmp_path / "cube.obj", scale)) == []


@pytest.mark.parametrize("suffix", ["ply", "off", "glb"])
def test_other_formats_trimesh_writes_are_read_with_their_scene_transforms(tmp_path, suffix):
    import trimesh

    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0])
    if suffix == "glb":  # a node transform: the mesh is placed by its scene
        moved = np.eye(4)
        moved[:3, 3] = [5.0, 0.0, 0.0]
        scene = trimesh.Scene()
        scene.add_geometry(box, transform=moved)
        scene.export(str(tmp_path / "box.glb"))
        offset = 5.0
    else:
        box.export(str(tmp_path / f"box.{suffix}"))
        offset = 0.0
    reading = read_mesh(tmp_path / f"box.{suffix}")
    assert (reading.stats.triangles, reading.stats.vertices) == (12, 8)
    assert reading.stats.volume == pytest.approx(6.0)
    np.testing.assert_allclose(reading.stats.lower, [offset - 0.5, -1.0, -1.5], atol=1e-6)


def test_coal_loader_disagreement_finds_coal_misreading_a_material_per_face(tmp_path):
    # Coal 3.0's assimp loader does not offset the vertex indices of a node's
    # second and later meshes (one per material). If this fails, it was fixed.
    reason = coal_loader_disagreement(write(tmp_path, "cube.obj", cube_obj()))
    assert reason is not None and "vertices instead of 8" in reason


def test_the_bvh_holds_the_reading(tmp_path):
    reading = read_mesh(write(tmp_path, "cube.obj", cube_obj()))
    vertices, triangles = bvh_arrays(reading.bvh)
    np.testing.assert_array_equal(vertices, reading.vertices)
    np.testing.assert_array_equal(triangles, reading.triangles)
    assert mesh_stats(vertices, triangles) == reading.stats


# --------------------------------------------------------------- refusals
BAD_FILES = {
    "missing.stl": None,
    "junk.stl": "this is not a mesh\n",
    "empty.obj": "",
    "nan.obj": "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "inf.obj": "v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "index.obj": "v 0 0 0\nv 1 0 0\nf 1 2 9\n",
    "points.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
    "junk.dae": "<COLLADA>",
    "part.3ds": "binary",
    "huge.obj": "v 0 0 0\nv 2e6 0 0\nv 0 1 0\nf 1 2 3\n",
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_a_bad_mesh_is_one_line_naming_the_file_and_field(tmp_path, name):
    if BAD_FILES[name] is not None:
        write(tmp_path, name, BAD_FILES[name])
    with pytest.raises(InputError) as info:
        read_mesh(tmp_path / name, source="robot.urdf", field="link[a].collision[0].mesh")
    message = str(info.value)
    assert "\n" not in message and name in message
    assert message.startswith("robot.urdf: link[a].collision[0].mesh: ")
    assert ".cpp" not in message and "From file" not in message


@pytest.mark.parametrize("scale", [(1.0, 0.0, 1.0), (1.0, float("nan"), 1.0), (1.0, 1.0)])
def test_a_bad_scale_is_refused(tmp_path, scale):
    with pytest.raises(InputError, match="scale"):
        read_mesh(write(tmp_path, "cube.obj", cube_obj()), scale)


def test_size_caps_refuse_before_building(tmp_path, monkeypatch):
    path = write(tmp_path, "cube.obj", cube_obj())
    monkeypatch.setattr(meshes, "MAX_MESH_TRIANGLES", 11)
    with pytest.raises(InputError, match="12 triangles, more than the 11"):
        read_mesh(path)
    monkeypatch.setattr(meshes, "MAX_MESH_BYTES", 10)
    with pytest.raises(InputError, match="bytes, more than the 10"):
        read_mesh(path)


def test_coal_error_text_drops_the_source_location_and_hint():
    raw = (
        "From file: /project/src/mesh_loader/assimp.cpp in function: void coal::internal::"
        "Loader::load(const std::string&) at line: 91 message: Could not load resource /x.stl\n"
        "Failed to determine STL storage representation for /x.stl.\n"
        "Hint: the mesh directory may be wrong.\n"
    )
    text = coal_error_text(RuntimeError(raw))
    assert text == (
        "Could not load resource /x.stl Failed to determine STL storage representation for /x.stl."
    )


# ------------------------------------------------------------------ cache
def test_a_file_is_read_once_until_it_changes(tmp_path):
    clear_mesh_cache()
    path = write(tmp_path, "cube.obj", cube_obj())
    before = mesh_cache_counts()
    first = read_mesh(path)
    again = read_mesh(str(path))
    assert again is first
    other_scale = read_mesh(path, (2.0, 2.0, 2.0))
    assert other_scale.stats.volume == pytest.approx(8.0)
    counts = mesh_cache_counts()
    assert counts["reads"] - before["reads"] == 2 and counts["hits"] - before["hits"] == 1
    # A changed file (another size and time) is read again.
    path.write_text(cube_obj() + "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 9 10 11\n")
    os.utime(path, ns=(1, 1))
    changed = read_mesh(path)
    assert changed.stats.triangles == 13 and first.stats.triangles == 12


def test_stats_disagreement_names_what_differs():
    cube = read_mesh_arrays(CUBE, CUBE_QUADS)
    assert cube.disagreement(cube) is None
    half = read_mesh_arrays(CUBE, CUBE_QUADS[:3])
    reason = cube.disagreement(half)
    assert "6 triangles instead of 12" in reason and "area 3 m^2 instead of 6" in reason


def read_mesh_arrays(vertices, quads) -> MeshStats:
    triangles = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return mesh_stats(np.asarray(vertices), np.asarray(triangles))
