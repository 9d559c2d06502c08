"""Headless OpenGL for MuJoCo: ``MUJOCO_GL`` chosen before ``mujoco`` is imported.

MuJoCo binds its OpenGL context type from ``MUJOCO_GL`` at ``import mujoco``: an unknown
value makes the import raise, a missing library makes rendering fail. Every labkit module
that imports ``mujoco`` first calls :func:`ensure_configured`, which decides once per
process by letting MuJoCo itself render one frame in a child process
(:mod:`labkit.gl_probe`):

* a ``MUJOCO_GL`` the user set is tried as it is, never swapped for another backend. If
  MuJoCo cannot render with it, ``MUJOCO_GL=disable`` is set, so ``import mujoco`` and
  kinematics keep working, and rendering raises :class:`GLUnavailableError` saying what
  failed, what to install and which backend works here;
* unset, on Linux: EGL (a GPU driver, or Mesa's llvmpipe), then OSMesa, then with a display
  MuJoCo's default (GLFW); the first that renders goes into ``MUJOCO_GL`` and
  ``PYOPENGL_PLATFORM``. On macOS and Windows MuJoCo's default (CGL, WGL) is used untried;
* ``mujoco`` imported before labkit: its binding is fixed. The environment as it is gets
  tried, and the error says to import labkit first and restart;
* grading mode (:class:`labkit.mode.Mode`): no probe, rendering off.

Software GL (OSMesa, or a ``GL_RENDERER`` naming llvmpipe and the like) makes
:func:`is_software` true: the fast render preset (:attr:`labkit.render.Preset.FAST`).
``LABKIT_GL_PROBE_DISABLE``: backends (``egl``, ``osmesa``, comma-separated) to treat as
missing without trying them; a test hook, and a way past a broken EGL driver.
"""

from __future__ import annotations

import os
import platform
import sys
from dataclasses import asdict, dataclass, field

from labkit import gl_probe, mode
from labkit.gl_probe import ProbeResult

__all__ = ["GLUnavailableError", "ProbeResult", "ensure_configured", "backend", "is_software",
           "renderer", "info", "require", "probe", "install_hint"]

_HEADLESS = ("egl", "osmesa")
#: The library each headless backend needs, and the Debian/Ubuntu packages that provide it.
_LIBRARIES = {"egl": ("libEGL", "libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri"),
              "osmesa": ("libOSMesa", "libosmesa6")}
_probe_cache = gl_probe._memory  # this process's probe results (tests reset it)


class GLUnavailableError(RuntimeError):
    """Offscreen rendering is not possible in this process; the message says how to fix it."""


@dataclass
class _State:
    requested: str | None               # MUJOCO_GL as the user set it (None = unset)
    late: bool                          # mujoco was imported before labkit configured it
    backend: str | None = None          # what rendering will use; None = unavailable
    reason: str | None = None           # why rendering is unavailable
    probes: dict = field(default_factory=dict)
    chosen: ProbeResult | None = None   # the probe that rendered with ``backend``


_state: _State | None = None


def _disabled_probes() -> set[str]:
    names = {x.strip().lower() for x in os.environ.get("LABKIT_GL_PROBE_DISABLE", "").split(",")
             if x.strip()}
    if names - set(_HEADLESS):
        raise ValueError(f"LABKIT_GL_PROBE_DISABLE names unknown backend(s) "
                         f"{sorted(names - set(_HEADLESS))}; expected a comma-separated subset "
                         f"of {list(_HEADLESS)}")
    return names


def probe(name: str) -> ProbeResult:
    """Let MuJoCo render one frame with ``name`` (``"egl"`` or ``"osmesa"``) in a child.

    Never raises for a missing library or driver: the failure is in ``.error``.
    """
    if name not in _HEADLESS:
        raise ValueError(f"name must be one of {list(_HEADLESS)}, got {name!r}")
    if name in _disabled_probes():
        return ProbeResult(name, False, error="disabled by LABKIT_GL_PROBE_DISABLE")
    return gl_probe.run({"MUJOCO_GL": name, "PYOPENGL_PLATFORM": name})


def install_hint(system: str | None = None) -> str:
    """How to get a working headless OpenGL, as a few lines of text for error messages."""
    system = system or platform.system()
    if system == "Darwin":
        return ("On macOS MuJoCo renders with the system OpenGL (CGL); leave MUJOCO_GL unset "
                "and run in a normal desktop session.")
    if system == "Windows":
        return ("On Windows MuJoCo renders with the desktop OpenGL driver (WGL/GLFW); leave "
                "MUJOCO_GL unset and update the graphics driver if rendering fails.")
    return ("Install a headless OpenGL library, then restart the Python process / kernel:\n"
            "  Debian/Ubuntu, EGL (GPU drivers or Mesa on the CPU):\n"
            f"    sudo apt-get install {_LIBRARIES['egl'][1]}\n"
            "  Debian/Ubuntu, OSMesa (CPU only):\n"
            f"    sudo apt-get install {_LIBRARIES['osmesa'][1]}\n"
            "  Google Colab: choose a GPU runtime (Runtime > Change runtime type); "
            "its NVIDIA driver provides EGL.\n"
            "Then leave MUJOCO_GL unset (labkit picks EGL, then OSMesa) or set it to the "
            "installed backend before anything imports mujoco.")


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _attempt(st: _State, name: str) -> ProbeResult:
    """Try ``name`` (a headless backend, or ``""``/another value: the environment as it is)."""
    res = st.probes[name or "default"] = probe(name) if name in _HEADLESS else gl_probe.run({})
    if res.ok:
        st.backend, st.chosen = res.backend, res
    return res


def _configure() -> _State:
    raw, late = os.environ.get("MUJOCO_GL"), "mujoco" in sys.modules
    name = (raw or "").strip().lower()
    st = _State(raw if name else None, late)
    if mode.run_mode() is mode.Mode.GRADING:  # renders are placeholders there: no probe, no context
        st.reason = "rendering is off while grading (LABKIT_MODE=grading)"
        if not late:
            os.environ["MUJOCO_GL"] = "disable"
        return st
    pyopengl = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if name:  # the user's choice, exactly
        if name in _HEADLESS and pyopengl not in ("", name):
            st.reason = (f"PYOPENGL_PLATFORM={pyopengl!r} conflicts with MUJOCO_GL={name!r}; "
                         f"unset PYOPENGL_PLATFORM or set it to {name!r}")
        elif (res := _attempt(st, name)).ok:
            if name in _HEADLESS:
                os.environ["PYOPENGL_PLATFORM"] = name
            return st
        elif res.stage == "disabled":
            st.reason = f"rendering is switched off by MUJOCO_GL={raw!r}"
            return st
        elif res.stage == "import":
            st.reason = f"MUJOCO_GL={raw!r} is not a backend MuJoCo can load here ({res.error})"
        else:
            st.reason = f"MUJOCO_GL={raw!r} was requested but MuJoCo cannot render with it: {res.error}"
            if res.backend not in _HEADLESS and not _has_display():
                st.reason += (f"; {res.backend} needs a display (DISPLAY or WAYLAND_DISPLAY), "
                              "and none is set")
        if not late:
            os.environ["MUJOCO_GL"] = "disable"  # so that `import mujoco` cannot fail on it
        return st
    if platform.system() != "Linux":  # macOS / Windows: MuJoCo's defaults are right
        st.backend = {"Darwin": "cgl", "Windows": "wgl"}.get(platform.system(), "glfw")
        return st
    if late:  # mujoco has bound its default context already: only that can be tried
        if not (res := _attempt(st, "")).ok:
            st.reason = ("mujoco was imported before labkit could choose an OpenGL backend, and "
                         f"MuJoCo's default ({res.backend}) cannot render here: {res.error}. "
                         "Restart the kernel and import labkit before mujoco, or set MUJOCO_GL "
                         "before importing mujoco")
        return st
    # PYOPENGL_PLATFORM set by the user narrows the choice; a display adds MuJoCo's default.
    candidates = [pyopengl] if pyopengl in _HEADLESS else ([] if pyopengl else list(_HEADLESS))
    for name in candidates + ([""] if _has_display() else []):
        if _attempt(st, name).ok:
            if name:
                os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = name
            return st
    st.reason = ("no headless OpenGL backend works here: " + "; ".join(
        f"{k}: {r.error}" for k, r in st.probes.items()) if candidates else
        f"PYOPENGL_PLATFORM={pyopengl!r} is set, which neither EGL nor OSMesa can use, and no "
        "display works")
    return st


def ensure_configured() -> str | None:
    """Choose ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) before mujoco is imported; idempotent.

    Returns :func:`backend`. Never raises because OpenGL is missing: that only matters once
    something renders (:func:`require`). The module docstring gives the rules.
    """
    global _state
    if _state is None:
        _state = _configure()
    return _state.backend


def _reset_for_tests() -> None:
    """Forget the decision and the per-process probe cache (env changes are not undone)."""
    global _state
    _state = None
    gl_probe.forget()


def backend() -> str | None:
    """The backend rendering will use (``"egl"``, ``"osmesa"``, ``"glfw"``, ``"cgl"``,
    ``"wgl"``), or ``None`` when rendering is unavailable in this process."""
    return ensure_configured()


def renderer() -> str | None:
    """GL renderer string of the chosen backend (``"llvmpipe (...)"``, ``"NVIDIA A100/PCIe/SSE2"``);
    ``None`` when unknown (not probed: macOS/Windows defaults) or no backend works."""
    ensure_configured()
    return _state.chosen.renderer if _state.chosen else None


def is_software() -> bool:
    """True when frames are rasterised on the CPU (OSMesa, or EGL on Mesa llvmpipe).

    Read from the renderer string of the probe's context, which MuJoCo created as it will
    for rendering; an unprobed default (macOS, Windows) reports False. Picks the fast preset.
    """
    ensure_configured()
    return bool(_state.chosen and _state.chosen.software)


def info() -> dict:
    """What was decided and why, for diagnostics (``print(labkit.gl.info())``)."""
    ensure_configured()
    return {"backend": _state.backend, "software": is_software(), "renderer": renderer(),
            "requested": _state.requested, "reason": _state.reason,
            "mujoco_imported_first": _state.late, "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
            "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM"),
            "probes": {k: asdict(v) for k, v in _state.probes.items()}}


def require() -> str:
    """The backend name, or :class:`GLUnavailableError` explaining how to get one.

    Called by :mod:`labkit.render` before it creates an OpenGL context.
    """
    name = ensure_configured()
    if name is not None:
        return name
    lines = [f"Offscreen rendering is unavailable: {_state.reason}."]
    req = (_state.requested or "").strip().lower()
    working = []
    if platform.system() == "Linux":
        if req in _LIBRARIES:
            lines.append(f"To use {req}, install {_LIBRARIES[req][0]} (Debian/Ubuntu): "
                         f"sudo apt-get install {_LIBRARIES[req][1]}")
        if req or _state.late:
            working = [b for b in _HEADLESS if b != req and probe(b).ok]
    if working:
        lines.append(f"{working[0]} works on this machine: set MUJOCO_GL={working[0]} (or unset "
                     "MUJOCO_GL) before mujoco is imported; in a notebook, restart the kernel.")
    else:
        lines.append(install_hint())
    lines.append("Kinematics (labkit, mujoco.mj_kinematics) work without OpenGL.")
    raise GLUnavailableError("\n".join(lines))
