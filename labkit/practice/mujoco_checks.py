"""Task 2's self-checks in MuJoCo: MJCF text that reproduces a chain, and a render loop.

:func:`check_mjcf` compiles the student's MJCF and compares the pose of a site with a
reference, as :func:`labkit.practice.check_pose` does; :func:`check_frames` compares the
frames of a render loop with MuJoCo's own ``mujoco.Renderer`` pictures of the same
configurations. MuJoCo is imported by the checks themselves, after
:func:`labkit.gl.ensure_configured` has chosen its OpenGL backend.
"""

from __future__ import annotations

import numpy as np

from labkit import gl
from labkit.lie import make_transform
from labkit.practice.feedback import FAILED, attempt, function_name, is_function, not_right_yet, returned_array
from labkit.practice.graded import check_pose, first_config

__all__ = ["check_mjcf", "check_frames"]


def check_mjcf(make_xml, *, site: str, reference, configs, nq: int | None = None,
               name: str | None = None) -> None:
    """Self-check of MJCF text: ``make_xml()`` returns a model's XML; MuJoCo compiles it
    (``mujoco.MjModel.from_xml_string``), and the pose of ``site`` read with the raw API
    (``qpos`` = theta, ``mj_kinematics``, ``site_xpos``/``site_xmat``) is compared with
    ``reference`` (a Chain or a function ``theta -> (4, 4)``) at ``configs``, as
    :func:`check_pose`. ``nq``: the number of joint values the model must have (default: the
    length of the first configuration). ``name``: the exercise's name in the messages (default:
    ``make_xml``'s). Prints; never raises."""
    gl.ensure_configured()
    import mujoco  # order-sensitive: after gl chose the OpenGL backend; heavy, so only in the checks

    if not is_function(make_xml, "the function that returns the MJCF text"):
        return
    name = name or function_name(make_xml)
    xml = attempt(make_xml, name)
    if xml is FAILED:
        return
    if not isinstance(xml, str):
        not_right_yet(f"{name} should return the MJCF text (a str), got a {type(xml).__name__}.")
        return
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:
        not_right_yet(f"MuJoCo could not read the MJCF from {name}:\n{err}")
        return
    first = first_config(configs)
    want = len(first) if nq is None else int(nq)
    if model.nq != want:
        not_right_yet(f"the model should have {want} joint values (qpos), it has {model.nq}: is every "
               "joint a hinge, inside the right body?")
        return
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    if sid < 0:
        sites = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)]
        not_right_yet(f"the model has no site named {site!r} (its sites: {sites}): add "
               f"<site name=\"{site}\" .../>.")
        return
    data = mujoco.MjData(model)

    def site_pose(theta):
        data.qpos[:] = theta
        mujoco.mj_kinematics(model, data)
        return make_transform(data.site_xmat[sid].reshape(3, 3), data.site_xpos[sid])

    site_pose.__name__ = f"site {site!r} of your MJCF"
    check_pose(site_pose, configs, reference=reference)


def check_frames(fn, model, traj, *, width: int = 160, height: int = 120) -> None:
    """Self-check of a render loop ``fn(model, data, traj, width, height) -> frames``: one
    ``(height, width, 3)`` uint8 image per row of ``traj`` (T, nq), each showing ``model`` at
    that configuration from the model's default free camera. Compared with MuJoCo's own
    ``mujoco.Renderer`` loop on the same frames (a few grey levels of difference are
    allowed). Prints; never raises."""
    gl.ensure_configured()
    import mujoco  # order-sensitive: after gl chose the OpenGL backend; heavy, so only in the checks

    if not is_function(fn):
        return
    name = function_name(fn)
    traj = np.asarray(traj, dtype=float)
    if traj.ndim != 2 or traj.shape[1] != model.nq:
        raise ValueError(f"traj must have shape (T, {model.nq}), got {traj.shape}")
    data = mujoco.MjData(model)
    frames = attempt(fn, name, model, data, traj, width, height)
    if frames is FAILED:
        return
    arr = returned_array(frames, name, "a list of images", "", "`return frames`")
    if arr is None:
        return
    want = (len(traj), height, width, 3)
    if arr.shape != want:
        not_right_yet(f"{name} should return {len(traj)} images of shape ({height}, {width}, 3), one per "
               f"configuration; got an array of shape {arr.shape}.")
        return
    if arr.dtype != np.uint8:
        not_right_yet(f"{name} should return the images as renderer.render() gives them (uint8), got {arr.dtype}.")
        return
    if len(arr) > 1 and np.all(arr == arr[:1]):
        not_right_yet(f"all {len(arr)} frames are the same picture: write each theta into data.qpos and "
               "call mujoco.mj_forward(model, data) before renderer.update_scene(data).")
        return
    reference = _reference_frames(model, traj, width, height)
    # distance[k, j]: mean grey-level difference of frame k and MuJoCo's picture of traj[j].
    # Quality settings (shadows, multisampling) change a few levels; another pose changes more.
    distance = np.abs(arr[:, None].astype(np.int16) - reference[None].astype(np.int16)).mean(axis=(2, 3, 4))
    nearest = distance.argmin(axis=1)
    bad = [k for k in range(len(traj)) if nearest[k] != k or distance[k, k] > 25]
    if not bad:
        print(f"{name}: correct, {len(traj)} frames of {width}x{height}, each the configuration it "
              "should show")
        return
    k = bad[0]
    not_right_yet(f"frame {k} does not show traj[{k}] (mean difference {distance[k, k]:.0f} grey levels from "
           f"MuJoCo's own picture of it{'; it looks like traj[%d]' % nearest[k] if nearest[k] != k else ''}): "
           "write traj[k] into data.qpos, call mujoco.mj_forward, then renderer.update_scene(data) "
           "(the default free camera) and renderer.render(), once per configuration, in order.")


def _reference_frames(model, traj, width, height) -> np.ndarray:
    """MuJoCo's own pictures ``(T, height, width, 3)`` of ``traj`` from the default free
    camera, without shadows, reflections or multisampling."""
    import mujoco  # order-sensitive: check_frames configured gl before calling this

    g, q = model.vis.global_, model.vis.quality
    saved = (g.offwidth, g.offheight, q.offsamples)
    g.offwidth, g.offheight, q.offsamples = max(g.offwidth, width), max(g.offheight, height), 0
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    finally:
        g.offwidth, g.offheight, q.offsamples = saved
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    data = mujoco.MjData(model)
    out = []
    for theta in traj:
        data.qpos[:] = theta
        mujoco.mj_forward(model, data)
        renderer.update_scene(data)
        out.append(renderer.render())
    renderer.close()
    return np.stack(out)
