"""DH chains: kinematics against closed forms, box links, table validation."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import PLANAR8, dh_frames, dh_robot, planar_chain_dict
from hypothesis import given, settings
from hypothesis import strategies as st

from varplan_pin.core.errors import InputError
from varplan_pin.robots.dh import TOOL_FRAME, chain_from_dict, load_dh_file

ANGLES = st.floats(min_value=-np.pi, max_value=np.pi, allow_nan=False)

PLANAR_LENGTHS = [1.5, 1.0, 0.7, 0.4]
BASE_XYZ = (0.3, -0.2, 0.5)
BASE_YAW = 0.4

# A spatial 5-DOF chain exercising every DH parameter (theta, d, a, alpha).
SPATIAL_ROWS = [
    {"type": "revolute", "a": 0.0, "alpha": np.pi / 2, "d": 0.4, "theta": 0.1},
    {"type": "revolute", "a": 0.6, "alpha": 0.0, "d": 0.0, "theta": -0.3},
    {"type": "revolute", "a": 0.2, "alpha": np.pi / 2, "d": 0.1, "theta": 0.0},
    {"type": "revolute", "a": 0.0, "alpha": -np.pi / 2, "d": 0.5, "theta": 0.2},
    {"type": "revolute", "a": 0.15, "alpha": 0.7, "d": 0.05, "theta": 0.0},
]
SPATIAL_BASE_XYZ = (0.1, 0.2, 0.3)
SPATIAL_BASE_RPY = (0.2, -0.1, 0.5)

# Revolute, prismatic, revolute.
PRISMATIC_ROWS = [
    {"type": "revolute", "a": 0.5, "alpha": np.pi / 2, "d": 0.2},
    {"type": "prismatic", "a": 0.3, "alpha": -np.pi / 2, "d": 0.1, "lower": 0.0, "upper": 0.8},
    {"type": "revolute", "a": 0.4, "alpha": 0.0, "d": 0.0},
]


@pytest.fixture(scope="module")
def planar_robot():
    return dh_robot(planar_chain_dict(PLANAR_LENGTHS, width=0.2))


@pytest.fixture(scope="module")
def planar_robot_with_base():
    return dh_robot(
        planar_chain_dict(
            PLANAR_LENGTHS, width=0.2, base_xyz=list(BASE_XYZ), base_rpy=[0, 0, BASE_YAW]
        )
    )


@pytest.fixture(scope="module")
def spatial_robot():
    return dh_robot(
        {
            "width": 0.05,
            "base_xyz": list(SPATIAL_BASE_XYZ),
            "base_rpy": list(SPATIAL_BASE_RPY),
            "joints": SPATIAL_ROWS,
        }
    )


@pytest.fixture(scope="module")
def prismatic_robot():
    return dh_robot({"width": 0.05, "joints": PRISMATIC_ROWS})


def planar_tool(lengths, q) -> np.ndarray:
    """Closed form: the sum of the link vectors at the absolute angles."""
    angles = np.cumsum(q)
    return np.array([np.sum(lengths * np.cos(angles)), np.sum(lengths * np.sin(angles)), 0.0])


def base_transform(xyz, rpy) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = pin.rpy.rpyToMatrix(*rpy)
    m[:3, 3] = xyz
    return m


# --------------------------------------------------------------- kinematics
@settings(max_examples=50, deadline=None)
@given(q=st.lists(ANGLES, min_size=4, max_size=4))
def test_planar_tool_is_the_sum_of_link_vectors(planar_robot, q):
    q = np.array(q)
    np.testing.assert_allclose(
        planar_robot.tool_position(q), planar_tool(np.array(PLANAR_LENGTHS), q), atol=1e-12
    )


@settings(max_examples=30, deadline=None)
@given(q=st.lists(ANGLES, min_size=4, max_size=4))
def test_planar_base_placement_moves_the_whole_arm(planar_robot_with_base, q):
    q = np.array(q)
    local = planar_tool(np.array(PLANAR_LENGTHS), q)
    c, s = np.cos(BASE_YAW), np.sin(BASE_YAW)
    expected = np.array(BASE_XYZ) + np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ local
    np.testing.assert_allclose(planar_robot_with_base.tool_position(q), expected, atol=1e-12)


def test_planar_eight_link_arm_of_the_paper(planar8):
    """Stretched along x the tool is at the sum of the lengths, 54."""
    assert planar8.num_joints == 8
    np.testing.assert_allclose(planar8.tool_position(np.zeros(8)), [54.0, 0.0, 0.0], atol=1e-12)
    q = np.full(8, np.pi / 8)
    lengths = np.array([8, 8, 7, 7, 6, 6, 6, 6], dtype=float)
    np.testing.assert_allclose(planar8.tool_position(q), planar_tool(lengths, q), atol=1e-10)
    np.testing.assert_allclose(planar8.lower, -3.14159)
    np.testing.assert_allclose(planar8.upper, 3.14159)
    assert planar8.reach == pytest.approx(54.0)


@settings(max_examples=50, deadline=None)
@given(q=st.lists(ANGLES, min_size=5, max_size=5))
def test_spatial_chain_matches_hand_written_dh_product(spatial_robot, q):
    q = np.array(q)
    base = base_transform(SPATIAL_BASE_XYZ, SPATIAL_BASE_RPY)
    expected = dh_frames(SPATIAL_ROWS, q, base)[-1]
    placement = spatial_robot.tool_placement(q)
    np.testing.assert_allclose(spatial_robot.tool_position(q), expected[:3, 3], atol=1e-12)
    np.testing.assert_allclose(placement.translation, expected[:3, 3], atol=1e-12)
    np.testing.assert_allclose(placement.rotation, expected[:3, :3], atol=1e-12)


def test_spatial_chain_tool_jacobian_matches_finite_differences(spatial_robot):
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q = spatial_robot.random_configuration(rng)
        jac = spatial_robot.tool_jacobian(q)
        assert jac.shape == (6, 5)
        fd = np.column_stack(
            [
                (spatial_robot.tool_position(q + h * e) - spatial_robot.tool_position(q - h * e))
                / (2 * h)
                for e in np.eye(5)
            ]
        )
        np.testing.assert_allclose(jac[:3], fd, atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(
    q1=ANGLES,
    q3=ANGLES,
    slide=st.floats(0.0, 0.8),
    delta=st.floats(-0.3, 0.3),
)
def test_prismatic_joint_moves_the_tool_along_its_z_axis(prismatic_robot, q1, q3, slide, delta):
    slide = min(max(slide, 0.0), 0.8)
    moved = min(max(slide + delta, 0.0), 0.8)
    q_a, q_b = np.array([q1, slide, q3]), np.array([q1, moved, q3])
    frames = dh_frames(PRISMATIC_ROWS, q_a)
    z_axis = frames[1][:3, 2]  # the prismatic joint slides along z of frame j - 1
    displacement = prismatic_robot.tool_position(q_b) - prismatic_robot.tool_position(q_a)
    np.testing.assert_allclose(displacement, (moved - slide) * z_axis, atol=1e-12)
    np.testing.assert_allclose(prismatic_robot.tool_position(q_a), frames[-1][:3, 3], atol=1e-12)


def test_prismatic_base_joint_lifts_the_tool_vertically():
    robot = dh_robot(
        {
            "width": 0.1,
            "joints": [
                {"type": "prismatic", "a": 0.0, "lower": -1.0, "upper": 2.0},
                {"type": "revolute", "a": 1.0},
            ],
        }
    )
    for lift in (-1.0, 0.0, 0.7, 2.0):
        for angle in (0.0, 1.0):
            np.testing.assert_allclose(
                robot.tool_position([lift, angle]),
                [np.cos(angle), np.sin(angle), lift],
                atol=1e-12,
            )
    np.testing.assert_allclose(robot.lower, [-1.0, -np.pi])
    np.testing.assert_allclose(robot.upper, [2.0, np.pi])


def test_tool_frame_is_the_last_dh_frame(spatial_robot):
    assert spatial_robot.model.existFrame(TOOL_FRAME)
    q = np.array([0.3, -0.2, 0.5, 1.0, -0.4])
    pin.framesForwardKinematics(spatial_robot.model, spatial_robot.data, q)
    tool = spatial_robot.data.oMf[spatial_robot.model.getFrameId(TOOL_FRAME)]
    np.testing.assert_allclose(tool.translation, spatial_robot.tool_position(q), atol=1e-12)


def test_joint_limits_are_taken_from_the_table():
    robot = dh_robot(
        {
            "width": 0.1,
            "joints": [
                {"a": 1.0, "lower": -0.5, "upper": 1.5},
                {"a": 1.0},
                {"type": "prismatic", "a": 0.5},
            ],
        }
    )
    np.testing.assert_allclose(robot.lower, [-0.5, -np.pi, -1.0])
    np.testing.assert_allclose(robot.upper, [1.5, np.pi, 1.0])


# ------------------------------------------------------------------- geometry
def link_geometries(robot):
    return {g.name: g for g in robot.collision_model.geometryObjects}


def test_box_links_have_the_right_size():
    width = 0.25
    robot = dh_robot(
        {
            "width": width,
            "joints": [
                {"a": 2.0},
                {"a": 0.0, "d": 0.0},  # zero length: a cube
                {"a": 0.3, "d": 0.4},  # length sqrt(a^2 + d^2)
                {"type": "prismatic", "a": 0.6, "d": 5.0},  # slider: only the a part
                {"type": "prismatic", "a": 0.0},  # slider without offset: a cube
            ],
        }
    )
    geoms = link_geometries(robot)
    assert sorted(geoms) == [f"link{j}_0" for j in range(1, 6)]
    expected = {1: 2.0, 2: width, 3: 0.5, 4: 0.6, 5: width}
    for j, length in expected.items():
        shape = geoms[f"link{j}_0"].geometry
        assert isinstance(shape, coal.Box)
        np.testing.assert_allclose(2 * np.asarray(shape.halfSide), [length, width, width])
        # The paper's normalisation length is the link length (at least the width).
        assert robot.link_lengths[f"link{j}_0"] == pytest.approx(max(length, width))


def test_box_links_join_consecutive_dh_origins(spatial_robot):
    """Each box is centred between frames j-1 and j, its long side along the link."""
    base = base_transform(SPATIAL_BASE_XYZ, SPATIAL_BASE_RPY)
    geom_model = spatial_robot.collision_model
    geom_data = pin.GeometryData(geom_model)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = spatial_robot.random_configuration(rng)
        frames = dh_frames(SPATIAL_ROWS, q, base)
        pin.updateGeometryPlacements(
            spatial_robot.model, spatial_robot.data, geom_model, geom_data, q
        )
        for j in range(1, 6):
            index = geom_model.getGeometryId(f"link{j}_0")
            placement = geom_data.oMg[index]
            start, end = frames[j - 1][:3, 3], frames[j][:3, 3]
            np.testing.assert_allclose(placement.translation, 0.5 * (start + end), atol=1e-12)
            link = end - start
            if np.linalg.norm(link) > 1e-9:
                axis = placement.rotation[:, 0]
                np.testing.assert_allclose(
                    abs(axis @ link), np.linalg.norm(link), rtol=1e-10, atol=1e-12
                )


def test_adjacent_links_are_not_checked_against_each_other(spatial_robot):
    for j in range(1, 5):
        assert (f"link{j}_0", f"link{j + 1}_0") in spatial_robot.disabled_pairs
    assert ("link1_0", "link3_0") not in spatial_robot.disabled_pairs


def test_dh_file_of_the_paper_loads():
    chain = load_dh_file(PLANAR8)
    assert chain.name == "planar8"
    assert chain.width == 1.0
    assert [row.a for row in chain.joints] == [8, 8, 7, 7, 6, 6, 6, 6]
    assert all(row.type == "revolute" for row in chain.joints)


def test_defaults_of_a_minimal_table():
    chain = chain_from_dict({"width": 0.5, "joints": [{"a": 1.0}]}, source="/x/arm.yaml")
    assert chain.name == "arm"
    row = chain.joints[0]
    assert (row.type, row.alpha, row.d, row.theta) == ("revolute", 0.0, 0.0, 0.0)
    assert (row.lower, row.upper) == (-np.pi, np.pi)
    assert chain.base_xyz == (0.0, 0.0, 0.0) and chain.base_rpy == (0.0, 0.0, 0.0)


# ----------------------------------------------------------------- validation
VALID = {"name": "t", "width": 0.1, "joints": [{"a": 1.0}, {"a": 0.5}]}


def with_changes(**changes):
    data = yaml.safe_load(yaml.safe_dump(VALID))
    for key, value in changes.items():
        data[key] = value
    return data


def with_row(index, **changes):
    data = with_changes()
    data["joints"][index].update(changes)
    return data


@pytest.mark.parametrize(
    ("data", "fragments"),
    [
        (with_changes(lenght=3), ["lenght"]),
        (with_row(1, alpah=0.1), ["joints[1]", "alpah"]),
        (with_row(0, lower=1.0, upper=-1.0), ["joints[0]", "lower"]),
        (with_row(1, type="prismatic", lower=0.5, upper=0.4), ["joints[1]", "lower"]),
        (with_row(0, a="eight"), ["joints[0].a", "eight"]),
        (with_row(1, d=[1.0]), ["joints[1].d"]),
        (with_row(1, theta=True), ["joints[1].theta"]),
        (with_row(0, upper=float("nan")), ["joints[0].upper"]),
        (with_row(0, lower=None), ["joints[0].lower"]),
        (with_row(0, type="spherical"), ["joints[0].type", "spherical"]),
        (with_changes(width=-0.1), ["width"]),
        (with_changes(width=0), ["width"]),
        (with_changes(width="wide"), ["width"]),
        (with_changes(base_xyz=[0, 0]), ["base_xyz"]),
        (with_changes(base_rpy=[0, "x", 0]), ["base_rpy[1]"]),
        (with_changes(joints=[]), ["joints"]),
        (with_changes(joints={"a": 1}), ["joints"]),
        (with_changes(joints=[3.0]), ["joints[0]"]),
    ],
)
def test_bad_tables_raise_input_error_naming_the_field(data, fragments):
    with pytest.raises(InputError) as info:
        chain_from_dict(data, source="arm.yaml")
    message = str(info.value)
    assert "arm.yaml" in message
    for fragment in fragments:
        assert fragment in message


@pytest.mark.parametrize("missing", ["width", "joints"])
def test_missing_required_fields_are_named(missing):
    data = with_changes()
    del data[missing]
    with pytest.raises(InputError, match=missing):
        chain_from_dict(data, source="arm.yaml")


def test_table_must_be_a_mapping():
    with pytest.raises(InputError, match="mapping"):
        chain_from_dict([1, 2, 3], source="arm.yaml")


def test_dh_file_errors_name_the_file(tmp_path):
    missing = tmp_path / "missing.yaml"
    with pytest.raises(InputError, match="missing.yaml"):
        load_dh_file(missing)
    broken = tmp_path / "broken.yaml"
    broken.write_text("width: [1, 2\njoints: {")
    with pytest.raises(InputError) as info:
        load_dh_file(broken)
    assert str(broken) in str(info.value) and "YAML" in str(info.value)
    bad_row = tmp_path / "bad_row.yaml"
    bad_row.write_text("width: 1\njoints:\n  - {a: 1.0, lower: 2.0, upper: 1.0}\n")
    with pytest.raises(InputError) as info:
        load_dh_file(bad_row)
    assert str(bad_row) in str(info.value) and "joints[0]" in str(info.value)


def test_input_error_is_a_value_error_with_source_and_field():
    with pytest.raises(ValueError) as info:
        chain_from_dict(with_row(0, a="x"), source="arm.yaml")
    assert isinstance(info.value, InputError)
    assert info.value.source == "arm.yaml"
    assert info.value.field == "joints[0].a"
