"""labkit.practice: self-checks that print (never raise), fallbacks, worked derivations."""

from __future__ import annotations

import numpy as np
import pytest

import labkit as lk
from labkit import lie, practice, robots


def _out(capsys, fn, *args, **kwargs) -> str:
    fn(*args, **kwargs)                       # never raises
    return capsys.readouterr().out


def blank(*args):
    raise NotImplementedError()


def test_labkit_log_passes_the_check(capsys):
    assert "correct in all three cases" in _out(capsys, practice.check_log_so3, lie.log_so3)


def test_the_worked_log_is_not_shipped():
    # The exercise's solution is the instructor's (labkit.practice.solutions, not published).
    assert not hasattr(practice, "log_so3_textbook")
    from labkit.practice import lie_checks
    assert not hasattr(lie_checks, "log_so3_textbook")


def _case3_only(R):
    c = (np.trace(R) - 1) / 2
    if c >= 1:
        return np.zeros(3)
    theta = np.arccos(np.clip(c, -1, 1))
    return lie.unskew((R - R.T) / (2 * np.sin(theta))) * theta


@pytest.mark.parametrize("fn, message", [
    (lambda R: -lie.log_so3(R), "the sign is flipped"),
    (lambda R: lie.log_so3(R) / max(np.linalg.norm(lie.log_so3(R)), 1e-300), "unit axis"),
    (_case3_only, "did not reach case 2"),
    (lambda R: lie.skew(lie.log_so3(R)), "3x3 matrix"),
    (lambda R: None, "forget `return`"),
    (lambda R: 1 / 0, "ZeroDivisionError"),
])
def test_wrong_logs_get_feedback_that_names_the_mistake(capsys, fn, message):
    out = _out(capsys, practice.check_log_so3, fn)
    assert message in out and "Not right yet" in out


def test_r33_column_fails_at_every_half_turn_in_the_xy_plane(capsys):
    def r33_only(R):
        c = (np.trace(R) - 1) / 2
        if c <= -1 and R[2, 2] < 1 - 1e-9 and not np.isclose(R[0, 0], 1) and not np.isclose(R[1, 1], 1):
            return np.pi * np.array([R[0, 2], R[1, 2], 1 + R[2, 2]]) / np.sqrt(2 * (1 + R[2, 2]))
        return lie.log_so3(R)
    out = _out(capsys, practice.check_log_so3, r33_only)
    assert "(0.6, 0.8, 0)" in out and "largest 1 + r_kk" in out


@pytest.mark.parametrize("check, args", [
    (practice.check_log_so3, ()), (practice.check_rodrigues, ()), (practice.check_exp_se3, ()),
    (practice.check_pose, ({"a": np.zeros(3)},)), (practice.check_jacobian, ({"a": np.zeros(3)},)),
])
def test_an_unwritten_exercise_says_not_yet_without_raising(capsys, check, args):
    kwargs = {"reference": robots.three_r()} if args else {}
    out = _out(capsys, check, blank, *args, **kwargs)
    assert "blank: not yet written" in out and "wrong" not in out


def test_screws_and_mjcf_not_yet(capsys):
    assert "not yet written" in _out(capsys, practice.check_screws, blank, 1.0, reference=robots.three_r())
    assert "wrist_xml: not yet written" in _out(capsys, practice.check_mjcf, blank, site="ee",
                                                reference=robots.three_r(), configs={"a": np.zeros(3)},
                                                name="wrist_xml")


def test_right_answers_pass(capsys):
    arm = robots.three_r()
    assert "correct in all 4 cases" in _out(capsys, practice.check_rodrigues, lambda w, t: lie.exp_so3(w * t))
    assert "correct in all 4 cases" in _out(capsys, practice.check_exp_se3, lie.exp_se3)
    assert "correct at all 2" in _out(capsys, practice.check_pose, arm.fk, {"a": np.zeros(3), "b": np.ones(3)},
                                      reference=arm)
    assert "right" in _out(capsys, practice.check_screws, lambda: (arm.S_list, arm.M), reference=arm)
    assert "correct" in _out(capsys, practice.check_mjcf, practice.three_r_mjcf, site="ee", reference=arm,
                             configs={"a": np.zeros(3), "b": np.radians([30, -45, 60])})


def test_known_mistakes_are_named(capsys):
    out = _out(capsys, practice.check_rodrigues, lambda w, t: lie.exp_so3(w * t).T)
    assert "transposed" in out
    out = _out(capsys, practice.check_exp_se3, lambda S, t: lie.make_transform(lie.exp_so3(S[:3] * t), S[3:] * t))
    assert "G(theta) v" in out
    arm = robots.three_r()
    S = arm.S_list.copy()
    S[:, 1] *= -1
    out = _out(capsys, practice.check_screws, lambda: (S, arm.M), reference=arm)
    assert "joint 2" in out and "wrong way" in out
    out = _out(capsys, practice.check_pose, lambda th: arm.fk(np.degrees(th)), {"b": np.ones(3)}, reference=arm)
    assert "degrees" in out


def test_mjcf_that_does_not_compile_is_reported(capsys):
    out = _out(capsys, practice.check_mjcf, lambda: "<mujoco><worldbody><body></mujoco>", site="ee",
               reference=robots.three_r(), configs={"a": np.zeros(3)})
    assert "could not read the MJCF" in out


def test_a_check_whose_function_raises_names_the_error(capsys):
    def broken(*args):
        return 1 / 0

    out = _out(capsys, practice.check_mjcf, broken, site="ee", reference=robots.three_r(),
               configs={"a": np.zeros(3)})
    assert out.startswith("Not right yet. broken raised ZeroDivisionError: division by zero")
    import mujoco  # after labkit (imported above), which chose the OpenGL backend

    model = mujoco.MjModel.from_xml_string(practice.three_r_mjcf())
    out = _out(capsys, practice.check_frames, broken, model, np.zeros((2, model.nq)))
    assert out.startswith("Not right yet. broken raised ZeroDivisionError")


def test_or_labkit_falls_back_once_and_says_so(capsys):
    f = practice.or_labkit(blank, lambda x: 2 * x, "double")
    assert f(2) == 4 and f(3) == 6
    assert capsys.readouterr().out.count("blank is not yet written: the cells below use double instead.") == 1
    g = practice.or_labkit(lambda x: x + 1, lambda x: 0)
    assert g(1) == 2
    with pytest.raises(TypeError):
        practice.or_labkit(1, lambda: 0)
    h = practice.or_labkit(lambda: 1 / 0, lambda: 0)
    with pytest.raises(ZeroDivisionError):     # a real error is not hidden
        h()


def test_urdf_screws_matches_the_urdf_chain(tmp_path):
    from labkit import urdf

    text = '''<robot name="rp"><link name="base"/><link name="arm"/><link name="tool"/>
      <joint name="turn" type="revolute"><parent link="base"/><child link="arm"/>
        <origin xyz="0 0 0.5" rpy="0 0 0.3"/><axis xyz="0 0 1"/></joint>
      <joint name="reach" type="prismatic"><parent link="arm"/><child link="tool"/>
        <origin xyz="0.1 0 0" rpy="0 1.5708 0"/><axis xyz="0 0 1"/></joint></robot>'''
    robot = urdf.parse_urdf(text)
    S, M, homes = practice.urdf_screws(robot.path("base", "tool"))
    chain = urdf.chain_from_urdf(robot, "base", "tool")
    np.testing.assert_allclose(S, chain.S_list, atol=1e-12)
    np.testing.assert_allclose(M, chain.M, atol=1e-12)
    assert list(homes) == ["arm", "tool"]


def test_three_r_mjcf_validates():
    with pytest.raises(ValueError, match="L1"):
        practice.three_r_mjcf(-1.0)
    with pytest.raises(TypeError, match="wrist"):
        practice.three_r_mjcf(wrist=3)
