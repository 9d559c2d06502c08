"""labkit.render: images, trajectories, presets, camera framing, video files, grading mode.

Renders are small (<= 160x120) and few, so the module runs in a few seconds on a CPU.
Tests that need OpenGL are skipped when no headless backend works (test_gl covers that
case); argument checking and grading mode are tested everywhere.
"""

from __future__ import annotations

import os
import pathlib
import warnings

import numpy as np
import pytest

from labkit import gl, media, render, trajectory

import mujoco  # noqa: E402  after labkit, which picks the GL backend MuJoCo binds at import

REPO = pathlib.Path(__file__).resolve().parents[1]
MENAGERIE = pathlib.Path(os.environ.get("MENAGERIE_ROOT", REPO.parent / "shared" / "menagerie"))
ARM = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]

needs_gl = pytest.mark.skipif(gl.backend() is None, reason="no headless OpenGL backend here")


def _load(rel: str) -> mujoco.MjModel:
    path = MENAGERIE / rel
    if not path.is_file():
        pytest.skip(f"{path} not found (set MENAGERIE_ROOT)")
    return mujoco.MjModel.from_xml_path(str(path))


@pytest.fixture(scope="module")
def so101() -> mujoco.MjModel:
    return _load("robotstudio_so101/scene.xml")


@pytest.fixture(scope="module")
def ur5e() -> mujoco.MjModel:
    return _load("universal_robots_ur5e/scene.xml")


@pytest.fixture
def student(monkeypatch):
    monkeypatch.delenv("LABKIT_MODE", raising=False)


Q_A = np.deg2rad([50, -20, -30, 40, -15, 0])
Q_B = np.deg2rad([-40, 30, 20, -60, 90, 20])


# --------------------------------------------------------------------------- images

@needs_gl
def test_so101_frame_is_not_blank_and_depends_on_pose(so101, student):
    with render.RobotRenderer(so101, 160, 120, camera=dict(azimuth=160, elevation=-20)) as r:
        r.frame(np.stack([Q_A, Q_B]))          # one camera for both poses
        a, b = r.render(Q_A), r.render(Q_B)
    assert a.shape == (120, 160, 3) and a.dtype == np.uint8
    assert a.std() > 20 and b.std() > 20
    assert np.abs(a.astype(int) - b).mean() > 3  # the arm moved on screen


@needs_gl
def test_joints_subset_equals_full_qpos(so101, student):
    assert so101.qpos0[5] == 0.0  # gripper home, which the subset leaves in place
    with render.RobotRenderer(so101, 64, 48, joints=ARM) as sub, \
            render.RobotRenderer(so101, 64, 48) as full:
        cam = render.frame_camera(so101, Q_A, aspect=64 / 48)
        sub._camera = full._camera = cam
        np.testing.assert_array_equal(sub.render(Q_A[:5]), full.render(Q_A))


def _robot_pixels(model, cam, width, height) -> np.ndarray:
    """Oracle: MuJoCo's segmentation render; True where a non-world geom is visible."""
    r = mujoco.Renderer(model, height, width)
    try:
        d = mujoco.MjData(model)
        d.qpos[:] = Q_A[: model.nq] if model.nq == 6 else 0
        mujoco.mj_forward(model, d)
        r.update_scene(d, camera=cam)
        r.enable_segmentation_rendering()
        seg = r.render()
    finally:
        r.close()
    objid, objtype = seg[..., 0], seg[..., 1]
    geom = objtype == int(mujoco.mjtObj.mjOBJ_GEOM)
    robot = np.zeros_like(geom)
    robot[geom] = model.geom_bodyid[objid[geom]] != 0
    return robot


@needs_gl
@pytest.mark.parametrize("name", ["so101", "ur5e"])
def test_camera_frames_the_robot(name, request):
    model = request.getfixturevalue(name)
    w, h = 160, 120
    q = Q_A[: model.nq] if model.nq == 6 else np.zeros(model.nq)
    cam = render.frame_camera(model, q, aspect=w / h)
    robot = _robot_pixels(model, cam, w, h)
    rows, cols = np.flatnonzero(robot.any(axis=1)), np.flatnonzero(robot.any(axis=0))
    assert rows.size and cols.size, "the robot is not in view"
    # nothing cut off at the borders, and the robot fills most of one image dimension
    assert rows[0] > 0 and rows[-1] < h - 1 and cols[0] > 0 and cols[-1] < w - 1
    fill = max((rows[-1] - rows[0] + 1) / h, (cols[-1] - cols[0] + 1) / w)
    assert fill > 0.55, f"robot fills only {fill:.0%} of the frame"


@needs_gl
def test_presets_and_caller_model_untouched(so101, student):
    vis = so101.vis
    before = (vis.quality.shadowsize, vis.quality.offsamples, vis.global_.offwidth,
              vis.global_.offheight)
    assert render.resolve_preset("auto") == ("fast" if gl.is_software() else "default")
    fast = render.render_image(so101, Q_A, width=96, height=72, preset="fast")
    full = render.render_image(so101, Q_A, width=96, height=72, preset="default")
    assert np.abs(fast.astype(int) - full).mean() > 1  # shadows/reflection/skybox change pixels
    # wider than the model's 640x480 offscreen buffer: enlarged for this context only
    big = render.render_image(so101, Q_A, width=700, height=490, preset="fast")
    assert big.shape == (490, 700, 3)
    after = (vis.quality.shadowsize, vis.quality.offsamples, vis.global_.offwidth,
             vis.global_.offheight)
    assert after == before


@needs_gl
def test_data_is_rendered_and_not_modified(so101, student):
    d = mujoco.MjData(so101)
    d.qpos[:] = Q_B
    mujoco.mj_forward(so101, d)
    img_data = render.render_image(so101, data=d, width=64, height=48)
    img_q = render.render_image(so101, Q_B, width=64, height=48)
    np.testing.assert_array_equal(img_data, img_q)
    moved = render.render_image(so101, Q_A, data=d, width=64, height=48)
    np.testing.assert_array_equal(d.qpos, Q_B)   # the caller's data is untouched
    assert np.abs(moved.astype(int) - img_q).mean() > 1


# --------------------------------------------------------------------------- trajectories, files

@needs_gl
def test_trajectory_video_files_roundtrip(so101, tmp_path, student):
    import mediapy
    traj = trajectory.interpolate(np.zeros(5), Q_A[:5], 5)
    frames = render.render_trajectory(so101, traj, width=96, height=64, joints=ARM,
                                      progress=False)
    assert frames.shape == (5, 64, 96, 3) and frames.dtype == np.uint8
    assert np.abs(frames[0].astype(int) - frames[-1]).mean() > 1
    mp4 = render.save_video(frames, tmp_path / "arm.mp4", fps=10)
    back = mediapy.read_video(mp4)
    assert back.shape == frames.shape
    assert back.metadata.fps == pytest.approx(10)
    assert np.abs(back.astype(int) - frames).mean() < 8  # lossy, but the same pictures
    gif = render.save_video(frames, tmp_path / "arm.gif", fps=10)
    assert mediapy.read_video(gif).shape == frames.shape


@needs_gl
def test_animate_returns_video_that_shows_itself(so101, tmp_path, student):
    video = render.animate(so101, trajectory.sinusoid(0.3, [0.5] * 6, 0.2, 10), fps=10,
                           width=64, height=48, path=tmp_path / "a.mp4", progress=True)
    assert len(video) == 2 and video.frames.shape == (2, 48, 64, 3)
    assert (tmp_path / "a.mp4").stat().st_size > 0
    assert "<video" in video._repr_html_()
    assert "2 frames" in repr(video)


@needs_gl
def test_ur5e_renders(ur5e, student):
    img = render.render_image(ur5e, np.deg2rad([30, -45, 60, -30, 45, -60]), width=80, height=60)
    assert img.shape == (60, 80, 3) and img.std() > 20


# --------------------------------------------------------------------------- errors (no GL)

def test_wrong_qpos_length_names_what_is_expected(so101, student):
    with pytest.raises(ValueError, match=r"nq = 6.*shoulder_pan.*gripper.*joints="):
        render.render_trajectory(so101, np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"2 values, one per joint in joints=\(shoulder_pan, elbow_flex\)"):
        render.render_trajectory(so101, np.zeros((3, 5)), joints=["shoulder_pan", "elbow_flex"])
    with pytest.raises(ValueError, match="render_image"):
        render.render_trajectory(so101, np.zeros(6))
    with pytest.raises(ValueError, match="no joint named 'elbow'"):
        render.render_trajectory(so101, np.zeros((3, 1)), joints=["elbow"])
    with pytest.raises(ValueError, match="NaN"):
        render.render_trajectory(so101, np.full((2, 6), np.nan))


def test_argument_errors(so101, student):
    with pytest.raises(ValueError, match="preset"):
        render.render_image(so101, preset="ultra")
    with pytest.raises(ValueError, match="width"):
        render.render_image(so101, width=0)
    with pytest.raises(TypeError, match="height"):
        render.render_image(so101, height=48.5)
    with pytest.raises(ValueError, match="no camera named"):
        render.render_image(so101, camera="top")
    with pytest.raises(ValueError, match="camera dict keys"):
        render.render_image(so101, camera={"zoom": 2})
    from labkit.robots import three_r
    with pytest.raises(TypeError, match="chain_to_model"):
        render.render_image(three_r())
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        render.save_video(np.zeros((2, 8, 8, 3), np.uint8), "clip.avi")
    with pytest.raises(ValueError, match=r"\(T, H, W, 3\)"):
        render.save_video(np.zeros((8, 8, 3), np.uint8), "clip.mp4")
    with pytest.raises(ValueError, match="fps"):
        render.save_video(np.zeros((2, 8, 8, 3), np.uint8), "clip.mp4", fps=0)
    with pytest.raises(ValueError, match=r"values in \[0, 255\].*must lie in \[0, 1\]"):
        render.save_video(np.linspace(0.0, 255.0, 2 * 8 * 8 * 3).reshape(2, 8, 8, 3), "clip.mp4")
    with pytest.raises(ValueError, match="NaN"):
        render.save_video(np.full((2, 8, 8, 3), np.nan), "clip.mp4")


def test_grading_mode_returns_placeholders_without_gl(so101, monkeypatch):
    monkeypatch.setenv("LABKIT_MODE", "grading")
    frames = render.render_trajectory(so101, np.zeros((100, 6)), width=640, height=480)
    assert frames.shape == (3, 48, 64, 3) and not frames.any()
    assert render.render_image(so101, Q_A).shape == (48, 64, 3)
    with pytest.raises(ValueError, match="nq = 6"):   # inputs are still checked
        render.render_trajectory(so101, np.zeros((100, 4)))
    video = render.Video(frames, 30)
    assert video._repr_html_() is None
    render.show_video(frames, fps=30)  # silently nothing


def test_show_outside_notebook_warns_once(monkeypatch, student):
    monkeypatch.setattr(media, "_warned_no_notebook", False)
    frames = np.zeros((2, 8, 8, 3), np.uint8)
    with pytest.warns(UserWarning, match="not running in a notebook"):
        render.show_video(frames, fps=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        render.show_image(frames[0])


def test_frame_camera_checks_data(so101):
    with pytest.raises(TypeError, match="data must be a mujoco.MjData, got int"):
        render.frame_camera(so101, data=3)
    d = mujoco.MjData(so101)
    mujoco.mj_kinematics(so101, d)
    assert render.frame_camera(so101, data=d).distance > 0


def test_show_draws_mujoco_visualization_and_is_validated():
    """show= builds MuJoCo's MjvOption: joint arrows (mjVIS_JOINT) and one kind of frame."""
    import mujoco

    from labkit import render

    opt = render.scene_option(("joints", "site_frames"))
    assert opt.flags[mujoco.mjtVisFlag.mjVIS_JOINT] == 1
    assert opt.frame == mujoco.mjtFrame.mjFRAME_SITE and all(opt.sitegroup)
    assert render.scene_option("body_frames").frame == mujoco.mjtFrame.mjFRAME_BODY
    with pytest.raises(ValueError, match="unknown name"):
        render.scene_option(("joint",))
    with pytest.raises(ValueError, match="one kind of frame"):
        render.scene_option(("site_frames", "body_frames"))
    with pytest.raises(TypeError):
        render.scene_option(3)
