"""Backend selection (labkit.gl): each scenario runs in a fresh interpreter.

MUJOCO_GL is read once per process, when mujoco is imported, so every case starts a
child Python with its own environment and reports back as JSON. What a case must show:
``import mujoco`` never crashes, kinematics works, and rendering either works or raises
GLUnavailableError with the packages to install.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from labkit import gl, gl_probe

# Clean slate for the children: no inherited backend choice or probe hooks.
_GL_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "LABKIT_GL_PROBE_DISABLE", "LABKIT_MODE",
            "MUJOCO_EGL_DEVICE_ID", "DISPLAY", "WAYLAND_DISPLAY")

# The child: optionally imports mujoco first, configures, checks kinematics against a
# closed form, then tries a 32x24 render and reports everything.
_CHILD = textwrap.dedent(r"""
    import json, os, sys
    out = {}
    if os.environ.get("CHILD_IMPORT_MUJOCO_FIRST"):
        import mujoco
    import labkit.gl as gl
    out["backend"] = gl.ensure_configured()
    out["software"] = gl.is_software()
    out["renderer"] = gl.renderer()
    out["info"] = gl.info()
    out["MUJOCO_GL"] = os.environ.get("MUJOCO_GL")
    out["PYOPENGL_PLATFORM"] = os.environ.get("PYOPENGL_PLATFORM")
    import mujoco, numpy as np
    # hinge about z at the origin, child geom 1 m along x: at qpos = pi/2 it is at (0, 1, 0)
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><light pos="0 0 3"/><body name="a"><joint type="hinge" axis="0 0 1"/>'
        '<geom type="box" size=".1 .1 .1"/><body name="b" pos="1 0 0">'
        '<geom type="sphere" size=".2" rgba="1 0 0 1"/></body></body></worldbody></mujoco>')
    d = mujoco.MjData(m)
    d.qpos[0] = np.pi / 2
    mujoco.mj_kinematics(m, d)
    out["kin_err"] = float(np.abs(d.xpos[m.body("b").id] - [0, 1, 0]).max())
    from labkit import render
    try:
        img = render.render_image(m, [0.3], width=32, height=24)
        out["render"] = {"shape": list(img.shape), "std": float(img.std())}
    except gl.GLUnavailableError as e:
        out["render"] = {"error": str(e)}
    print("RESULT" + json.dumps(out))
""")


def _clean_env(**env) -> dict:
    full = {k: v for k, v in os.environ.items() if k not in _GL_VARS}
    full.update({k: v for k, v in env.items() if v is not None})
    return full


def _child(**env) -> dict:
    proc = subprocess.run([sys.executable, "-c", _CHILD], env=_clean_env(**env),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"child crashed (status {proc.returncode}):\n{proc.stderr}"
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT"))
    return json.loads(line[len("RESULT"):])


@pytest.fixture(scope="module")
def available() -> dict:
    """Which headless backends really work here, probed with the children's clean env."""
    code = ("import json; from labkit import gl; "
            "print(json.dumps({n: gl.probe(n).ok for n in ('egl', 'osmesa')}))")
    proc = subprocess.run([sys.executable, "-c", code], env=_clean_env(), capture_output=True,
                          text=True, timeout=60, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _assert_kinematics(res):
    assert res["kin_err"] < 1e-12


def _assert_rendered(res):
    assert "error" not in res["render"], res["render"].get("error")
    assert res["render"]["shape"] == [24, 32, 3]
    assert res["render"]["std"] > 5  # a red ball and a box on black, not a blank frame


def _assert_render_error(res, *words):
    err = res["render"].get("error")
    assert err is not None, "rendering should have raised GLUnavailableError"
    for w in words:
        assert w in err, f"{w!r} missing from the error message:\n{err}"


# --------------------------------------------------------------------------- automatic choice

def test_default_choice_prefers_egl(available):
    res = _child()
    _assert_kinematics(res)
    if available["egl"]:
        assert res["backend"] == "egl"
        assert res["MUJOCO_GL"] == "egl" and res["PYOPENGL_PLATFORM"] == "egl"
        _assert_rendered(res)
        # software iff the probe context's renderer is a CPU rasteriser
        is_cpu = any(s in (res["renderer"] or "").lower() for s in ("llvmpipe", "softpipe", "swrast"))
        assert res["software"] == is_cpu
    elif available["osmesa"]:
        assert res["backend"] == "osmesa" and res["software"] is True
        _assert_rendered(res)
    else:
        assert res["backend"] is None and res["MUJOCO_GL"] is None
        _assert_render_error(res, "libegl1", "libosmesa6")


def test_egl_hidden_falls_back_to_osmesa_or_clear_error(available):
    res = _child(LABKIT_GL_PROBE_DISABLE="egl")
    _assert_kinematics(res)
    assert res["info"]["probes"]["egl"]["ok"] is False
    if available["osmesa"]:
        assert res["backend"] == "osmesa"
        assert res["MUJOCO_GL"] == "osmesa" and res["PYOPENGL_PLATFORM"] == "osmesa"
        assert res["software"] is True
        osmesa = res["info"]["probes"]["osmesa"]
        assert "Mesa" in osmesa["version"]   # the GL_VERSION of MuJoCo's OSMesa context
        assert res["renderer"] == osmesa["renderer"] and res["renderer"]
        _assert_rendered(res)
    else:
        assert res["backend"] is None
        assert res["MUJOCO_GL"] is None  # left unset: import mujoco must keep working
        _assert_render_error(res, "libegl1", "libosmesa6", "Kinematics")


def test_nothing_available_keeps_kinematics_and_names_packages():
    res = _child(LABKIT_GL_PROBE_DISABLE="egl,osmesa")
    _assert_kinematics(res)
    assert res["backend"] is None and res["MUJOCO_GL"] is None
    assert res["software"] is False
    _assert_render_error(res, "sudo apt-get install libegl1", "libosmesa6", "Colab")


def test_grading_mode_needs_no_gl():
    res = _child(LABKIT_GL_PROBE_DISABLE="egl,osmesa", LABKIT_MODE="grading")
    _assert_kinematics(res)
    assert res["render"] == {"shape": [48, 64, 3], "std": 0.0}
    # Not even a probe: a grading kernel (sandboxed, one per submission) starts without GL.
    assert res["info"]["probes"] == {} and res["MUJOCO_GL"] == "disable"


# --------------------------------------------------------------------------- user's choice

def test_requested_osmesa_missing_does_not_crash_import(available):
    # The hook makes the OSMesa probe fail as if libOSMesa were absent, wherever this runs.
    res = _child(MUJOCO_GL="osmesa", LABKIT_GL_PROBE_DISABLE="osmesa")
    _assert_kinematics(res)
    assert res["backend"] is None
    assert res["MUJOCO_GL"] == "disable"
    assert res["info"]["requested"] == "osmesa"
    _assert_render_error(res, "MUJOCO_GL='osmesa'", "libosmesa6")
    if available["egl"]:
        _assert_render_error(res, "egl works on this machine")


def test_requested_osmesa_really_missing(available):
    if available["osmesa"]:
        pytest.skip("libOSMesa is installed here")
    # Without labkit this exact setting makes `import mujoco` raise inside PyOpenGL.
    res = _child(MUJOCO_GL="osmesa")
    _assert_kinematics(res)
    assert res["backend"] is None
    _assert_render_error(res, "libOSMesa", "sudo apt-get install libosmesa6")


def test_requested_osmesa_available(available):
    if not available["osmesa"]:
        pytest.skip("libOSMesa is not installed (apt-get install libosmesa6)")
    res = _child(MUJOCO_GL="osmesa")
    assert res["backend"] == "osmesa" and res["software"] is True
    assert res["PYOPENGL_PLATFORM"] == "osmesa"
    _assert_rendered(res)


def test_bogus_value_does_not_crash_import():
    res = _child(MUJOCO_GL="nosuch")
    _assert_kinematics(res)
    assert res["backend"] is None and res["MUJOCO_GL"] == "disable"
    _assert_render_error(res, "MUJOCO_GL='nosuch'", "not a backend")


def test_disabled_by_user():
    res = _child(MUJOCO_GL="off")
    _assert_kinematics(res)
    assert res["backend"] is None
    _assert_render_error(res, "switched off")


def test_glfw_without_display_is_a_clear_error():
    res = _child(MUJOCO_GL="glfw")
    _assert_kinematics(res)
    assert res["backend"] is None
    _assert_render_error(res, "needs a display")


def test_conflicting_pyopengl_platform(available):
    if not available["egl"]:
        pytest.skip("EGL unavailable")
    res = _child(MUJOCO_GL="egl", PYOPENGL_PLATFORM="osmesa")
    _assert_kinematics(res)
    assert res["backend"] is None
    _assert_render_error(res, "PYOPENGL_PLATFORM='osmesa' conflicts")


def test_mujoco_imported_first_gets_a_clear_error(available):
    # Unset MUJOCO_GL and no display: MuJoCo binds GLFW at import, which labkit cannot
    # change afterwards; kinematics works and the error says how to get rendering back.
    res = _child(CHILD_IMPORT_MUJOCO_FIRST="1")
    _assert_kinematics(res)
    assert res["info"]["mujoco_imported_first"] is True
    assert res["backend"] is None and res["info"]["probes"]["default"]["ok"] is False
    _assert_render_error(res, "imported before labkit", "Restart the kernel", "Kinematics")
    if available["egl"]:
        _assert_render_error(res, "egl works on this machine: set MUJOCO_GL=egl")


def test_mujoco_imported_first_with_mujoco_gl_set(available):
    if not available["egl"]:
        pytest.skip("EGL unavailable")
    res = _child(CHILD_IMPORT_MUJOCO_FIRST="1", MUJOCO_GL="egl")
    assert res["info"]["mujoco_imported_first"] is True
    assert res["backend"] == "egl"
    _assert_rendered(res)


# --------------------------------------------------------------------------- in-process units

@pytest.fixture
def fresh_state(monkeypatch):
    """Let a test re-run the decision in this process, then put everything back."""
    saved_state, saved_cache = gl._state, dict(gl._probe_cache)
    for var in _GL_VARS:
        monkeypatch.delenv(var, raising=False)
    gl._reset_for_tests()
    yield
    gl._state = saved_state
    gl._probe_cache.clear()
    gl._probe_cache.update(saved_cache)


def test_macos_and_windows_force_nothing(fresh_state, monkeypatch):
    for system, expected in (("Darwin", "cgl"), ("Windows", "wgl")):
        gl._reset_for_tests()
        monkeypatch.setattr(gl.platform, "system", lambda s=system: s)
        assert gl.ensure_configured() == expected
        assert "MUJOCO_GL" not in os.environ and "PYOPENGL_PLATFORM" not in os.environ
        assert gl.is_software() is False
        assert "apt-get" not in gl.install_hint()


def test_probe_hook_validation(fresh_state, monkeypatch):
    monkeypatch.setenv("LABKIT_GL_PROBE_DISABLE", "egl,vulkan")
    with pytest.raises(ValueError, match="vulkan"):
        gl.probe("egl")
    with pytest.raises(ValueError, match="egl"):
        gl.probe("glx")


def test_probe_reports_failure_instead_of_raising(fresh_state, monkeypatch):
    monkeypatch.setenv("LABKIT_GL_PROBE_DISABLE", "osmesa")
    res = gl.probe("osmesa")
    assert res.ok is False and "LABKIT_GL_PROBE_DISABLE" in res.error
    assert res.software is True  # OSMesa is a CPU rasteriser by construction


def test_software_detection_from_renderer_string():
    cpu = gl.ProbeResult("egl", True, renderer="llvmpipe (LLVM 15.0.6, 256 bits)")
    gpu = gl.ProbeResult("egl", True, renderer="NVIDIA A100-SXM4-40GB/PCIe/SSE2")
    assert cpu.software and not gpu.software
    assert gl.ProbeResult("osmesa", True).software   # OSMesa rasterises on the CPU, always


def test_ensure_configured_decides_once(monkeypatch):
    first = gl.ensure_configured()

    def no_probe(*args, **kwargs):
        raise AssertionError("ensure_configured probed again")

    monkeypatch.setattr(gl_probe.subprocess, "run", no_probe)
    for _ in range(1000):
        assert gl.ensure_configured() == first


# --------------------------------------------------------------------------- probe cache

class _FakeChild:
    """Stands in for subprocess.run: answers like the probe child and counts the calls."""

    def __init__(self, answers):
        self.answers, self.calls = answers, []

    def __call__(self, cmd, env, **kwargs):
        self.calls.append(env["MUJOCO_GL"])
        out = self.answers[env["MUJOCO_GL"]]
        return subprocess.CompletedProcess(cmd, 0, stdout=json.dumps(out) + "\n", stderr="")


_EGL_OK = {"ok": True, "backend": "egl", "renderer": "NVIDIA H100/PCIe/SSE2", "vendor": "NVIDIA",
           "version": "4.6.0 NVIDIA"}
_OSMESA_FAILS = {"ok": False, "backend": "osmesa", "stage": "render",
                 "error": "NullFunctionError: OSMesaCreateContextExt is undefined"}


def test_working_probe_is_kept_on_disk_and_failures_are_not(fresh_state, monkeypatch, tmp_path):
    monkeypatch.setenv("LABKIT_CACHE_DIR", str(tmp_path))
    child = _FakeChild({"egl": _EGL_OK, "osmesa": _OSMESA_FAILS})
    monkeypatch.setattr(gl_probe.subprocess, "run", child)
    first = gl.probe("egl")
    assert first.ok and not first.cached and first.renderer == "NVIDIA H100/PCIe/SSE2"
    assert not gl.probe("osmesa").ok
    assert gl.probe("egl") is first and child.calls == ["egl", "osmesa"]   # per process
    gl._reset_for_tests()                                                   # "a new process"
    again = gl.probe("egl")
    assert again.cached and again.renderer == first.renderer and not again.software
    assert not gl.probe("osmesa").ok
    assert child.calls == ["egl", "osmesa", "osmesa"]   # the failure was tried again
    stored = json.loads((tmp_path / "gl-probe.json").read_text())
    assert [v["backend"] for v in stored.values()] == ["egl"]
    # Another environment (here another EGL device) is another key: probed afresh.
    gl._reset_for_tests()
    monkeypatch.setenv("MUJOCO_EGL_DEVICE_ID", "1")
    assert not gl.probe("egl").cached and child.calls[-1] == "egl"


def test_unreadable_cache_is_ignored(fresh_state, monkeypatch, tmp_path):
    monkeypatch.setenv("LABKIT_CACHE_DIR", str(tmp_path))
    (tmp_path / "gl-probe.json").write_text("{not json")
    monkeypatch.setattr(gl_probe.subprocess, "run", _FakeChild({"egl": _EGL_OK}))
    assert gl.probe("egl").ok
    assert len(json.loads((tmp_path / "gl-probe.json").read_text())) == 1   # rewritten


def test_second_process_reads_the_probe_from_disk(available, tmp_path):
    if not available["egl"]:
        pytest.skip("EGL unavailable")
    first = _child(LABKIT_CACHE_DIR=str(tmp_path))["info"]["probes"]["egl"]
    second = _child(LABKIT_CACHE_DIR=str(tmp_path))["info"]["probes"]["egl"]
    assert first["ok"] and not first["cached"]
    assert second["cached"] and second["renderer"] == first["renderer"]
