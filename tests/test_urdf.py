"""URDF -> Chain: against MuJoCo's own URDF importer, both SO-101 MJCFs, and by hand."""

from __future__ import annotations

import math

import modern_robotics as mr
import numpy as np
import pytest

from labkit import robots, sim
from labkit.lie import rotation_distance
from labkit.urdf import URDFError, chain_from_urdf, parse_urdf, snap_rpy

mujoco = sim.mujoco

SO101_JOINTS = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]
INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
            'ixy="0" ixz="0" iyz="0"/></inertial>')


def urdf(links, joints, name="r"):
    """A URDF string from link names and joint tuples (name, type, parent, child, extra xml)."""
    body = [f'<link name="{l}">{INERTIAL}</link>' for l in links]
    for jname, jtype, parent, child, extra in joints:
        body.append(f'<joint name="{jname}" type="{jtype}"><parent link="{parent}"/>'
                    f'<child link="{child}"/>{extra}</joint>')
    return f'<robot name="{name}">' + "".join(body) + "</robot>"


def errors(T, T_ref):
    """Largest position error (m) and orientation error (rad) over a batch of poses."""
    dp = np.linalg.norm(T[..., :3, 3] - T_ref[..., :3, 3], axis=-1).max()
    dr = rotation_distance(T[..., :3, :3], T_ref[..., :3, :3]).max()
    return float(dp), float(dr)


# --------------------------------------------------------------------------- by hand

def test_two_joint_urdf_by_hand():
    # joint 2 sits at (1, 0, 0) rotated +90 deg about x, so its z axis points along -y.
    text = urdf(["a", "b", "c", "tip"], [
        ("j1", "revolute", "a", "b", '<axis xyz="0 0 1"/><limit lower="-1" upper="2"/>'),
        ("j2", "revolute", "b", "c",
         f'<origin xyz="1 0 0" rpy="{math.pi / 2} 0 0"/><axis xyz="0 0 2"/><limit lower="-3" upper="3"/>'),
        ("f", "fixed", "c", "tip", '<origin xyz="0 0 0.5"/>'),
    ])
    c = chain_from_urdf(text, "a", "tip")
    S_expected = np.array([[0, 0, 1, 0, 0, 0],
                           [0, -1, 0, 0, 0, -1]], dtype=float).T   # v = -w x q, q = (1, 0, 0)
    np.testing.assert_allclose(c.S_list, S_expected, atol=1e-15)
    M_expected = np.array([[1, 0, 0, 1], [0, 0, -1, -0.5], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
    np.testing.assert_allclose(c.M, M_expected, atol=1e-15)
    assert c.joint_names == ("j1", "j2") and c.ee_name == "tip"
    np.testing.assert_array_equal(c.limits, [[-1, 2], [-3, 3]])


def test_prismatic_and_default_axis():
    text = urdf(["a", "b"], [("p", "prismatic", "a", "b",
                              '<origin xyz="0.3 0.2 0.1" rpy="0 0 1.5707963267948966"/>'
                              '<limit lower="0" upper="0.5"/>')])
    c = chain_from_urdf(text, "a", "b")
    # default axis (1, 0, 0) turned +90 deg about z is +y; a slide has omega = 0.
    np.testing.assert_allclose(c.S_list[:, 0], [0, 0, 0, 0, 1, 0], atol=1e-15)
    assert c.joint_types == ("prismatic",)


def test_rpy_order_is_z_y_x():
    r, p, y = 0.3, -0.7, 1.1
    text = urdf(["a", "b"], [("j", "continuous", "a", "b", f'<origin rpy="{r} {p} {y}"/>')])
    c = chain_from_urdf(text, "a", "b")
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    np.testing.assert_allclose(c.M[:3, :3], Rz @ Ry @ Rx, atol=1e-15)
    np.testing.assert_allclose(c.S_list[:3, 0], (Rz @ Ry @ Rx)[:, 0], atol=1e-15)
    assert c.limits is None  # continuous joints have no range


def test_snap_rpy():
    assert snap_rpy((1.5708, -3.14159, 4e-15)) == (math.pi / 2, -math.pi, 0.0)
    assert snap_rpy((0.0486795, 1.57085, 1.5709, 1.57)) == (0.0486795, math.pi / 2, 1.5709, 1.57)
    assert snap_rpy((1.5702,), tol=1e-3) == (math.pi / 2,)
    with pytest.raises(ValueError, match="tolerance"):
        snap_rpy((0.0,), tol=-1)


# --------------------------------------------------------------------------- MuJoCo's importer as oracle

def random_urdf(rng, n=5):
    links = [f"l{i}" for i in range(n + 2)]
    joints = []
    for i in range(n + 1):
        kind = "fixed" if i == 2 else ("prismatic" if i == 3 else rng.choice(["revolute", "continuous"]))
        xyz = " ".join(f"{x:.17g}" for x in rng.uniform(-0.3, 0.3, 3))
        rpy = " ".join(f"{x:.17g}" for x in rng.uniform(-3.1, 3.1, 3))
        axis = " ".join(f"{x:.17g}" for x in rng.normal(size=3))
        limit = '<limit lower="-2" upper="2" effort="1" velocity="1"/>' if kind in ("revolute", "prismatic") else ""
        joints.append((f"j{i}", kind, links[i], links[i + 1], f'<origin xyz="{xyz}" rpy="{rpy}"/>'
                       f'<axis xyz="{axis}"/>{limit}'))
    return urdf(links, joints), links[-1]


@pytest.mark.parametrize("seed", range(4))
def test_random_urdf_matches_mujoco_importer(seed):
    rng = np.random.default_rng(seed)
    text, tip = random_urdf(rng)
    c = chain_from_urdf(text, "l0", tip)
    model = mujoco.MjModel.from_xml_string(text)   # MuJoCo's own URDF parser: an independent reading
    kin = sim.Kinematics(model, joints=list(c.joint_names))
    th = rng.uniform(-2, 2, (20, c.n))
    dp, dr = errors(c.fk(th), kin.pose(th, body=tip))
    assert dp < 1e-12 and dr < 1e-12, (dp, dr)


# --------------------------------------------------------------------------- SO-ARM 101

@pytest.fixture(scope="module")
def so101_mjcf_models(so_arm100_root):
    out = {"menagerie": sim.so101_kinematics()}
    scene = so_arm100_root / "Simulation" / "SO101" / "scene.xml"
    if scene.is_file():
        out["so-arm100"] = sim.so101_kinematics(scene)
    return out


def test_so101_structure():
    c = robots.so101()
    assert c.n == 5 and list(c.joint_names) == SO101_JOINTS and c.ee_name == "gripper_link"
    assert c.joint_types == ("revolute",) * 5
    np.testing.assert_allclose(c.limits[0], [-1.91986, 1.91986])
    exact = robots.so101(exact=True)
    # snapping moves nothing by more than the rounding of the file's numbers
    assert 1e-7 < np.abs(exact.S_list - c.S_list).max() < 2e-5
    with pytest.raises(TypeError):
        robots.so101(exact="yes")


# Agreement with MuJoCo at random configurations, measured and explained:
# * the URDF writes pi/2 as 1.5708 and pi as 3.14159 (errors 3.7e-6 and 2.7e-6 rad);
#   the MJCFs use exact quaternions for those frames, so the rounded URDF chain is off
#   by ~2.5e-6 m and ~1.4e-5 rad;
# * snapped (exact=True) it matches the SO-ARM100 MJCF to rounding in position; both MJCFs
#   write the gripper body's quaternion with 6 digits (~1.5e-8 rad), and the Menagerie one
#   also drops the URDF's -8.98e-9 m y offset of the shoulder.
SO101_BOUNDS = {  # (exact, source): (max position error m, max orientation error rad)
    (False, "menagerie"): (1e-5, 3e-5), (False, "so-arm100"): (1e-5, 3e-5),
    (True, "menagerie"): (2e-8, 5e-8), (True, "so-arm100"): (1e-12, 5e-8),
}


@pytest.mark.parametrize("exact", [False, True])
@pytest.mark.parametrize("source", ["menagerie", "so-arm100"])
def test_so101_urdf_vs_mujoco(so101_mjcf_models, source, exact):
    if source not in so101_mjcf_models:
        pytest.skip("the SO-ARM100 repository copy (../shared/so-arm100) is not here")
    kin = so101_mjcf_models[source]
    assert kin.joint_names == tuple(SO101_JOINTS)
    c = robots.so101(exact=exact)
    th = np.random.default_rng(7).uniform(c.limits[:, 0], c.limits[:, 1], (100, 5))
    dp, dr = errors(c.fk(th), kin.pose(th, body="gripper"))
    print(f"SO-101 URDF (exact={exact}) vs {source} MJCF: position {dp:.3g} m, orientation {dr:.3g} rad")
    max_dp, max_dr = SO101_BOUNDS[exact, source]
    assert dp < max_dp and dr < max_dr
    if not exact:  # the rounding is really visible, not an artefact of the test
        assert dp > 1e-7 and dr > 1e-6

    # The screws and home pose read off the MJCF agree to the same level.
    cm = sim.chain_from_model(kin.model, ee_body="gripper", joints=SO101_JOINTS)
    tol = 2e-5 if not exact else 5e-8
    np.testing.assert_allclose(c.S_list, cm.S_list, atol=tol)
    np.testing.assert_allclose(c.M, cm.M, atol=tol)
    if source == "so-arm100":
        np.testing.assert_allclose(c.limits, cm.limits, atol=1e-5)
    else:  # Menagerie makes the wrist_roll range symmetric: upper 2.7438 instead of the URDF's 2.84121
        np.testing.assert_allclose(c.limits[:4], cm.limits[:4], atol=1e-5)
        np.testing.assert_allclose(cm.limits[4], [-2.7438473, 2.7438473])


def test_so101_lab_figures(so101_mjcf_models):
    """The numbers of LAB_SPEC Tasks 1.2 and 3.2, checked against independent oracles and printed."""
    c = robots.so101()
    np.set_printoptions(precision=6, suppress=True)
    print("\nSO-101 S_list (6x5):\n", c.S_list, "\nM:\n", c.M)
    th_a = np.radians([10, 20, -30, 40, -15])
    T_a = c.fk(th_a)
    print("FK at [10, 20, -30, 40, -15] deg:\n", T_a)
    np.testing.assert_allclose(T_a, mr.FKinSpace(c.M, c.S_list, th_a), atol=1e-14)
    np.testing.assert_allclose(T_a, so101_mjcf_models["menagerie"].pose(th_a, body="gripper"), atol=2e-5)

    th_b = np.radians([50, -20, -30, 40, -15])
    T_poe = c.fk(th_b)
    T_mj = so101_mjcf_models["menagerie"].pose(th_b, body="gripper")
    dp = np.linalg.norm(T_poe[:3, 3] - T_mj[:3, 3])
    dr = math.degrees(float(rotation_distance(T_poe[:3, :3], T_mj[:3, :3])))
    T_exact = robots.so101(exact=True).fk(th_b)
    dp_x = np.linalg.norm(T_exact[:3, 3] - T_mj[:3, 3])
    dr_x = math.degrees(float(rotation_distance(T_exact[:3, :3], T_mj[:3, :3])))
    print(f"POE vs MuJoCo at [50, -20, -30, 40, -15] deg: position {dp:.3g} m, orientation {dr:.3g} deg; "
          f"with exact angles: {dp_x:.3g} m, {dr_x:.3g} deg")
    assert 1e-8 < dp < 1e-5 and 1e-5 < dr < 2e-3
    assert dp_x < 2e-8 and dr_x < 5e-6


# --------------------------------------------------------------------------- errors

GOOD_J = '<axis xyz="0 0 1"/><limit lower="-1" upper="1"/>'


@pytest.mark.parametrize("text, match", [
    (urdf(["a"], [("j", "revolute", "a", "b", GOOD_J)]), "child link 'b', which is not declared"),
    (urdf(["a", "b"], [("j1", "revolute", "a", "b", GOOD_J), ("j2", "revolute", "b", "a", GOOD_J)]),
     "cycle"),
    (urdf(["a", "b", "c", "d"], [("j0", "revolute", "d", "a", GOOD_J), ("j1", "revolute", "a", "b", GOOD_J),
                                  ("j2", "revolute", "b", "c", GOOD_J), ("j3", "revolute", "c", "a", GOOD_J)]),
     "two parents"),
    (urdf(["a", "b", "c"], [("j1", "revolute", "a", "c", GOOD_J), ("j2", "revolute", "b", "c", GOOD_J)]),
     "link 'c' has two parents"),
    (urdf(["a", "b"], [("j", "hinge", "a", "b", GOOD_J)]), "type 'hinge'"),
    (urdf(["a", "b"], [("j", "revolute", "a", "b", '<origin xyz="0 0"/>')]), r"xyz> must have 3 numbers"),
    (urdf(["a", "b"], [("j", "revolute", "a", "b", '<origin rpy="0 x 0"/>')]), "rpy> must be 3 numbers"),
    (urdf(["a", "b"], [("j", "revolute", "a", "b", '<axis xyz="nan 0 1"/>')]), "NaN"),
    (urdf(["a", "b"], [("j", "revolute", "a", "b", '<limit lower="1" upper="-1"/>')]), "above upper"),
    (urdf(["a", "a"], []), "declared twice"),
    (urdf(["a", "b"], [("j", "revolute", "a", "a", GOOD_J)]), "to itself"),
    ('<robot name="r"><link name="a"></robot>', "well-formed"),
    ('<sdf version="1.6"/>', "<robot>"),
])
def test_parse_errors(text, match):
    with pytest.raises(URDFError, match=match):
        parse_urdf(text)


def test_cycle_below_a_chain_is_reported_without_hanging():
    # 'x' hangs below the cycle a -> b -> c -> a; the walk from 'x' must still stop.
    text = urdf(["a", "b", "c", "x"], [("j1", "revolute", "a", "b", GOOD_J), ("j2", "revolute", "b", "c", GOOD_J),
                                       ("j3", "revolute", "c", "a", GOOD_J), ("j4", "revolute", "c", "x", GOOD_J)])
    with pytest.raises(URDFError, match="cycle"):
        parse_urdf(text)


CHAIN3 = urdf(["a", "b", "c", "d"], [("j1", "revolute", "a", "b", GOOD_J),
                                     ("j2", "floating", "b", "c", ""),
                                     ("j3", "fixed", "c", "d", "")])


@pytest.mark.parametrize("base, tip, exc, match", [
    ("a", "c", URDFError, "floating"),
    ("a", "nope", URDFError, "tip_link 'nope' is not a link"),
    ("bb", "c", URDFError, "Did you mean 'b'"),
    ("c", "a", URDFError, "swap base_link and tip_link"),
    ("c", "d", URDFError, "no movable joint"),
    ("a", 3, TypeError, "link name"),
])
def test_chain_errors(base, tip, exc, match):
    with pytest.raises(exc, match=match):
        chain_from_urdf(CHAIN3, base, tip)


def test_zero_axis_and_sibling_branches():
    text = urdf(["a", "b", "c"], [("j1", "revolute", "a", "b", '<axis xyz="0 0 0"/>'),
                                  ("j2", "revolute", "a", "c", GOOD_J)])
    with pytest.raises(URDFError, match="zero <axis"):
        chain_from_urdf(text, "a", "b")
    with pytest.raises(URDFError, match="not a descendant"):
        chain_from_urdf(text, "b", "c")
    assert chain_from_urdf(text, "a", "c").n == 1


def test_source_types(tmp_path):
    text = urdf(["a", "b"], [("j", "revolute", "a", "b", GOOD_J)])
    f = tmp_path / "r.urdf"
    f.write_text(text)
    for src in (text, text.encode(), f, str(f), parse_urdf(text)):
        assert chain_from_urdf(src, "a", "b").n == 1
    with pytest.raises(FileNotFoundError):
        parse_urdf(tmp_path / "missing.urdf")
    with pytest.raises(TypeError, match="URDF file path or an XML string"):
        parse_urdf(42)


def test_snap_tolerance_accepts_numpy_scalars():
    assert snap_rpy((1.5708, 0.0, 0.0), np.float32(1e-4))[0] == math.pi / 2
    with pytest.raises(ValueError, match="snap tolerance"):
        snap_rpy((0.0, 0.0, 0.0), True)
