"""Headless OpenGL backend selection for MuJoCo rendering.

MuJoCo reads the ``MUJOCO_GL`` environment variable once, when ``mujoco`` is first
imported, and binds its offscreen OpenGL context type then. A wrong value is worse than
none: naming a backend whose library is missing (``MUJOCO_GL=osmesa`` without
libOSMesa) or an unknown name makes ``import mujoco`` itself raise, which would break
the kinematics half of the lab too. So every labkit module that imports ``mujoco``
first calls :func:`ensure_configured`, which decides once per process:

* ``MUJOCO_GL`` set by the user is respected. If it names ``egl`` or ``osmesa`` and that
  backend cannot start here, or it is not a value MuJoCo knows, labkit does **not**
  silently switch to another backend (an explicit request should not be second-guessed,
  and a silent switch would make timings and bug reports misleading). Instead it sets
  ``MUJOCO_GL=disable`` for this process (child processes inherit that), so
  ``import mujoco`` and all kinematics keep working, and rendering raises :class:`GLUnavailableError` saying what was asked for,
  why it failed, what to install and which backend does work here.
* Otherwise, on Linux, EGL is tried first (GPU drivers, and Mesa's llvmpipe on a CPU),
  then OSMesa (CPU only). The first that can create a context is written to
  ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` (PyOpenGL must use the same platform).
  If neither works, ``MUJOCO_GL`` stays unset (MuJoCo then defaults to GLFW, which
  needs a display: used when ``DISPLAY``/``WAYLAND_DISPLAY`` is set) and rendering
  raises :class:`GLUnavailableError` naming the packages to install.
* On macOS and Windows nothing is forced: MuJoCo's default (CGL/GLFW, WGL/GLFW) works
  with a desktop session.

The probes run in a short-lived child process (plain ``ctypes``, no third-party
imports, typically 0.1-0.3 s) so that a broken driver can crash the child, never the
caller. The result is cached for the life of the process.

If ``mujoco`` was already imported before labkit (for example by an earlier notebook
cell) while ``MUJOCO_GL`` was unset on a headless Linux machine, MuJoCo will have bound
the GLFW context, which cannot work without a display. In that case labkit rebinds
MuJoCo's offscreen context class to the probed EGL/OSMesa one, provided PyOpenGL has
not been initialised for another platform yet.

Environment variables read here:

``MUJOCO_GL``, ``PYOPENGL_PLATFORM``, ``MUJOCO_EGL_DEVICE_ID``
    as documented by MuJoCo and PyOpenGL.
``LABKIT_GL_PROBE_DISABLE``
    comma-separated backends (``egl``, ``osmesa``) whose probe should report failure,
    as if their libraries were missing. A test hook for the fallback paths; also a way
    to force OSMesa on a machine with a broken EGL driver.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from dataclasses import dataclass, field

__all__ = ["GLUnavailableError", "ProbeResult", "ensure_configured", "backend", "is_software",
           "renderer", "info", "require", "probe", "install_hint"]

#: Values of MUJOCO_GL that switch rendering off (MuJoCo's own list).
_DISABLED = ("disable", "disabled", "off", "false", "0")
#: Values MuJoCo accepts on Linux besides the disabling ones ("" = its default, GLFW).
_LINUX_VALID = ("enable", "enabled", "on", "true", "1", "glfw", "glx", "egl", "osmesa", "")
_PROBED = ("egl", "osmesa")
#: Substrings of GL_RENDERER strings of CPU rasterisers (Mesa llvmpipe/softpipe/swrast,
#: Google SwiftShader, Windows' fallback driver).
_SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer", "swiftshader",
                       "basic render driver")
#: Debian/Ubuntu packages that provide each headless backend.
_DEBIAN_PACKAGES = {"egl": "libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri", "osmesa": "libosmesa6"}
_PROBE_TIMEOUT_S = 20.0  # first EGL initialisation on some NVIDIA setups takes seconds


class GLUnavailableError(RuntimeError):
    """Offscreen rendering is not possible in this process; the message says how to fix it."""


@dataclass(frozen=True)
class ProbeResult:
    """Outcome of trying one backend in a child process.

    ``ok``: a context was created and made current. ``renderer``/``vendor``/``version``:
    the GL strings of that context (``None`` when the probe failed). ``error``: why not.
    """

    backend: str
    ok: bool
    renderer: str | None = None
    vendor: str | None = None
    version: str | None = None
    error: str | None = None
    seconds: float = 0.0

    @property
    def software(self) -> bool:
        """True when the context rasterises on the CPU (OSMesa always does)."""
        if self.backend == "osmesa":
            return True
        r = (self.renderer or "").lower()
        return any(s in r for s in _SOFTWARE_RENDERERS)


@dataclass
class _State:
    backend: str | None          # what rendering will use; None = unavailable
    requested: str | None        # MUJOCO_GL as the user set it (None = unset)
    reason: str | None = None    # why rendering is unavailable
    probes: dict = field(default_factory=dict)
    late: bool = False           # mujoco was imported before labkit configured it
    rebound: bool = False        # labkit rebound mujoco's GLContext after a late import


_state: _State | None = None
_probe_cache: dict[str, ProbeResult] = {}


# --------------------------------------------------------------------------- probing

# Runs in a child interpreter started with -I -S: stdlib only. Prints one JSON line per
# backend. Mirrors what MuJoCo's own context classes do, so "probe ok" means "MuJoCo's
# Renderer will get a context": EGL through an EGL *device* display (MuJoCo does not use
# the default display), desktop GL API, pbuffer-capable config; OSMesa through
# OSMesaCreateContextExt with a 24-bit depth / 8-bit stencil buffer.
_PROBE_SCRIPT = r"""
import ctypes, json, os, sys, time
vp, ci, cu, cs = ctypes.c_void_p, ctypes.c_int, ctypes.c_uint, ctypes.c_char_p

def load(names):
    errs = []
    for n in names:
        try:
            return ctypes.CDLL(n, mode=ctypes.RTLD_GLOBAL), None
        except OSError as e:
            errs.append(str(e))
    return None, "; ".join(errs)

def s(b):
    return b.decode("utf-8", "replace") if b else None

def egl():
    lib, err = load(["libEGL.so.1", "libEGL.so"])
    if lib is None:
        return {"error": "libEGL cannot be loaded (" + err + ")"}
    # PyOpenGL (used by MuJoCo's EGL context) needs desktop GL entry points too.
    gl, err = load(["libOpenGL.so.0", "libOpenGL.so", "libGL.so.1", "libGL.so"])
    if gl is None:
        return {"error": "libOpenGL/libGL cannot be loaded (" + err + ")"}
    lib.eglGetProcAddress.restype = vp
    lib.eglGetProcAddress.argtypes = [cs]
    def proc(name, restype, *args):
        p = lib.eglGetProcAddress(name.encode())
        return ctypes.CFUNCTYPE(restype, *args)(p) if p else None
    query_devices = proc("eglQueryDevicesEXT", cu, ci, ctypes.POINTER(vp), ctypes.POINTER(ci))
    platform_display = proc("eglGetPlatformDisplayEXT", vp, cu, vp, vp)
    if query_devices is None or platform_display is None:
        return {"error": "EGL has no device enumeration (EGL_EXT_device_enumeration / "
                         "EGL_EXT_platform_device), which headless rendering needs"}
    devices, n = (vp * 32)(), ci(0)
    if not query_devices(32, devices, ctypes.byref(n)) or n.value == 0:
        return {"error": "EGL reports no rendering devices (no GPU driver and no Mesa EGL "
                         "vendor library)"}
    # MuJoCo lists CUDA-capable (NVIDIA) devices first when the driver says which they
    # are, then the rest in EGL's order; a Mesa software device may come first otherwise.
    query_string = proc("eglQueryDeviceStringEXT", cs, vp, ci)
    def cuda(i):
        ext = query_string(devices[i], 0x3055) if query_string else None  # EGL_EXTENSIONS
        return bool(ext) and b"EGL_NV_device_cuda" in ext
    order = sorted(range(n.value), key=lambda i: not cuda(i))
    want = os.environ.get("MUJOCO_EGL_DEVICE_ID")
    if want is not None:
        try:
            k = int(want)
        except ValueError:
            return {"error": "MUJOCO_EGL_DEVICE_ID=%r is not an integer" % want}
        if not 0 <= k < n.value:
            return {"error": "MUJOCO_EGL_DEVICE_ID=%s but EGL has %d device(s)" % (want, n.value)}
        order = [order[k]]
    lib.eglInitialize.argtypes = [vp, vp, vp]
    lib.eglInitialize.restype = cu
    lib.eglQueryString.argtypes = [vp, ci]
    lib.eglQueryString.restype = cs
    lib.eglBindAPI.argtypes = [cu]
    lib.eglChooseConfig.argtypes = [vp, ctypes.POINTER(ci), ctypes.POINTER(vp), ci,
                                    ctypes.POINTER(ci)]
    lib.eglCreateContext.argtypes = [vp, vp, vp, vp]
    lib.eglCreateContext.restype = vp
    lib.eglMakeCurrent.argtypes = [vp, vp, vp, vp]
    lib.eglDestroyContext.argtypes = [vp, vp]
    lib.eglTerminate.argtypes = [vp]
    last = "no EGL device could be initialised"
    for i in order:
        dpy = platform_display(0x313F, devices[i], None)  # EGL_PLATFORM_DEVICE_EXT
        if not dpy or not lib.eglInitialize(dpy, None, None):
            last = "EGL device %d cannot be initialised" % i
            continue
        try:
            if not lib.eglBindAPI(0x30A2):  # EGL_OPENGL_API
                last = "EGL device %d has no desktop OpenGL API" % i
                continue
            # surface type pbuffer, renderable type OpenGL, RGBA8, depth 24, stencil 8
            attrs = (ci * 17)(0x3033, 0x1, 0x3040, 0x8, 0x3024, 8, 0x3023, 8, 0x3022, 8,
                              0x3021, 8, 0x3025, 24, 0x3026, 8, 0x3038)
            cfg, nc = vp(), ci(0)
            if not lib.eglChooseConfig(dpy, attrs, ctypes.byref(cfg), 1, ctypes.byref(nc)) \
                    or nc.value < 1:
                last = "EGL device %d has no suitable framebuffer config" % i
                continue
            ctx = lib.eglCreateContext(dpy, cfg, None, None)
            if not ctx:
                last = "EGL device %d cannot create an OpenGL context" % i
                continue
            try:
                if not lib.eglMakeCurrent(dpy, None, None, ctx):
                    last = "EGL device %d cannot make a context current without a surface" % i
                    continue
                get = proc("glGetString", cs, cu)
                if get is None:
                    get = gl.glGetString
                    get.restype, get.argtypes = cs, [cu]
                out = {"ok": True, "vendor": s(get(0x1F00)), "renderer": s(get(0x1F01)),
                       "version": s(get(0x1F02))}
                lib.eglMakeCurrent(dpy, None, None, None)
                return out
            finally:
                lib.eglDestroyContext(dpy, ctx)
        finally:
            lib.eglTerminate(dpy)
    return {"error": last}

def osmesa():
    lib, err = load(["libOSMesa.so", "libOSMesa.so.8", "libOSMesa.so.6"])
    if lib is None:
        return {"error": "libOSMesa cannot be loaded (" + err + ")"}
    lib.OSMesaCreateContextExt.argtypes = [cu, ci, ci, ci, vp]
    lib.OSMesaCreateContextExt.restype = vp
    lib.OSMesaMakeCurrent.argtypes = [vp, vp, cu, ci, ci]
    lib.OSMesaDestroyContext.argtypes = [vp]
    ctx = lib.OSMesaCreateContextExt(0x1908, 24, 8, 0, None)  # OSMESA_RGBA
    if not ctx:
        return {"error": "OSMesaCreateContextExt failed"}
    try:
        buf = ctypes.create_string_buffer(4 * 4 * 4)
        if not lib.OSMesaMakeCurrent(ctx, buf, 0x1401, 4, 4):  # GL_UNSIGNED_BYTE, 4x4
            return {"error": "OSMesaMakeCurrent failed"}
        get = lib.glGetString
        get.restype, get.argtypes = cs, [cu]
        return {"ok": True, "vendor": s(get(0x1F00)), "renderer": s(get(0x1F01)),
                "version": s(get(0x1F02))}
    finally:
        lib.OSMesaDestroyContext(ctx)

stop = sys.argv[1] == "first"
for name in sys.argv[2:]:
    t = time.perf_counter()
    try:
        res = {"egl": egl, "osmesa": osmesa}[name]()
    except Exception as e:  # a ctypes-level surprise is a failed probe, not a crash
        res = {"error": "%s: %s" % (type(e).__name__, e)}
    res.setdefault("ok", False)
    res["backend"], res["seconds"] = name, time.perf_counter() - t
    print(json.dumps(res), flush=True)
    if stop and res["ok"]:
        break
"""


def _disabled_probes() -> set[str]:
    raw = os.environ.get("LABKIT_GL_PROBE_DISABLE", "")
    names = {x.strip().lower() for x in raw.split(",") if x.strip()}
    unknown = names - set(_PROBED)
    if unknown:
        raise ValueError(f"LABKIT_GL_PROBE_DISABLE names unknown backend(s) {sorted(unknown)}; "
                         f"expected a comma-separated subset of {list(_PROBED)}")
    return names


def _run_probes(names: list[str], first_only: bool) -> list[ProbeResult]:
    """Probe ``names`` in one child process (stopping at the first success if asked)."""
    disabled = _disabled_probes()
    out, todo = [], []
    for name in names:
        if name in disabled:
            out.append(ProbeResult(name, False, error="disabled by LABKIT_GL_PROBE_DISABLE"))
        elif name in _probe_cache:
            out.append(_probe_cache[name])
        else:
            todo.append(name)
    if first_only and any(r.ok for r in out):
        todo = []
    if todo:
        cmd = [sys.executable, "-I", "-S", "-c", _PROBE_SCRIPT, "first" if first_only else "all",
               *todo]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=_PROBE_TIMEOUT_S,
                                  env=os.environ.copy())
            lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
            crash = None if proc.returncode == 0 else (
                f"probe process exited with status {proc.returncode}"
                + (f": {proc.stderr.strip().splitlines()[-1]}" if proc.stderr.strip() else ""))
        except (OSError, subprocess.SubprocessError, ValueError) as exc:
            lines, crash = [], f"probe process failed: {exc}"
        seen = {d["backend"]: d for d in lines}
        for name in todo:
            if name in seen:
                d = seen[name]
                res = ProbeResult(name, bool(d["ok"]), d.get("renderer"), d.get("vendor"),
                                  d.get("version"), d.get("error"), float(d.get("seconds", 0)))
            elif any(seen[k]["ok"] for k in seen) and first_only:
                continue  # not tried: an earlier backend already works
            else:  # the child died inside this probe (e.g. a segfaulting driver)
                res = ProbeResult(name, False, error=crash or "probe produced no result")
            _probe_cache[name] = res
            out.append(res)
    order = {n: i for i, n in enumerate(names)}
    return sorted(out, key=lambda r: order[r.backend])


def probe(name: str) -> ProbeResult:
    """Try backend ``name`` (``"egl"`` or ``"osmesa"``) in a child process; cached.

    Never raises for a missing library or driver: the failure is in ``.error``.
    """
    if name not in _PROBED:
        raise ValueError(f"name must be one of {list(_PROBED)}, got {name!r}")
    return _run_probes([name], first_only=False)[0]


# --------------------------------------------------------------------------- hints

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
            f"    sudo apt-get install {_DEBIAN_PACKAGES['egl']}\n"
            "  Debian/Ubuntu, OSMesa (CPU only):\n"
            f"    sudo apt-get install {_DEBIAN_PACKAGES['osmesa']}\n"
            "  Google Colab: choose a GPU runtime (Runtime > Change runtime type); "
            "its NVIDIA driver provides EGL.\n"
            "Then leave MUJOCO_GL unset (labkit picks EGL, then OSMesa) or set it to the "
            "installed backend before anything imports mujoco.")


# --------------------------------------------------------------------------- configuration

def _set_pyopengl(name: str) -> str | None:
    """Make PYOPENGL_PLATFORM agree with ``name``; returns a reason string on conflict."""
    current = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if not current:
        if "OpenGL.platform" in sys.modules:
            # PyOpenGL picked its platform when first imported; it cannot change now.
            chosen = type(sys.modules["OpenGL.platform"].PLATFORM).__name__.lower()
            if name not in chosen:
                return (f"PyOpenGL was already initialised for another platform ({chosen}) "
                        f"before labkit could select {name}")
        os.environ["PYOPENGL_PLATFORM"] = name
        return None
    if current != name:
        return (f"PYOPENGL_PLATFORM={current!r} conflicts with MUJOCO_GL={name!r}; unset "
                f"PYOPENGL_PLATFORM or set it to {name!r}")
    return None


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _bound_context_backend() -> str | None:
    """The backend of the GLContext class an already-imported mujoco has bound."""
    gl_context = sys.modules.get("mujoco.rendering.classic.gl_context")
    cls = getattr(gl_context, "GLContext", None) if gl_context else None
    if cls is None:
        return None
    mod = getattr(cls, "__module__", "")
    for name in ("egl", "osmesa", "glfw", "cgl", "wgl"):
        if mod.startswith(f"mujoco.{name}"):
            return name
    return "unavailable"  # MuJoCo's placeholder class: the backend failed to import


def _rebind(name: str) -> str | None:
    """Point an already-imported mujoco at backend ``name``; returns a reason on failure."""
    conflict = _set_pyopengl(name)
    if conflict:
        return conflict
    try:
        if name == "egl":
            from mujoco.egl import GLContext
        else:
            from mujoco.osmesa import GLContext
    except Exception as exc:  # noqa: BLE001 - PyOpenGL raises several types here
        return f"importing mujoco.{name} failed: {type(exc).__name__}: {exc}"
    gl_context = sys.modules["mujoco.rendering.classic.gl_context"]
    # Renderer looks the class up on this module each time it creates a context.
    gl_context.GLContext = GLContext
    mujoco = sys.modules["mujoco"]
    if hasattr(mujoco, "GLContext"):
        mujoco.GLContext = GLContext
    os.environ["MUJOCO_GL"] = name
    return None


def _configure_linux() -> _State:
    raw = os.environ.get("MUJOCO_GL")
    requested = raw.strip().lower() if raw is not None else None
    late = "mujoco" in sys.modules

    if requested in _DISABLED:
        return _State(None, raw, f"rendering is switched off by MUJOCO_GL={raw!r}", late=late)

    if requested:  # the user chose; respect it
        if requested not in _LINUX_VALID:
            reason = (f"MUJOCO_GL={raw!r} is not a backend MuJoCo knows on Linux "
                      "(expected egl, osmesa or glfw)")
            if not late:
                os.environ["MUJOCO_GL"] = "disable"  # so that `import mujoco` does not raise
            return _State(None, raw, reason, late=late)
        if requested in _PROBED:
            res = probe(requested)
            st = _State(requested, raw, probes={requested: res}, late=late)
            if not res.ok:
                st.backend = None
                st.reason = f"MUJOCO_GL={raw!r} was requested but {requested} cannot start: {res.error}"
                if not late:
                    os.environ["MUJOCO_GL"] = "disable"
            else:
                conflict = _set_pyopengl(requested)
                if conflict:
                    st.backend, st.reason = None, conflict
            return st
        # glfw / glx / enable: windowed contexts. Respected as is; they need a display.
        name = "glfw"
        if not _has_display():
            return _State(None, raw, f"MUJOCO_GL={raw!r} needs a display (DISPLAY or "
                                     "WAYLAND_DISPLAY), and none is set", late=late)
        return _State(name, raw, late=late)

    # Nothing requested: pick. A PYOPENGL_PLATFORM the user set narrows the choice.
    pyopengl = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    candidates = [pyopengl] if pyopengl in _PROBED else ([] if pyopengl else list(_PROBED))
    results = _run_probes(candidates, first_only=True) if candidates else []
    st = _State(None, raw, probes={r.backend: r for r in results}, late=late)
    chosen = next((r.backend for r in results if r.ok), None)

    if late:
        bound = _bound_context_backend()
        if bound in ("egl", "osmesa"):  # e.g. PYOPENGL_PLATFORM made mujoco pick it
            st.backend = bound
            return st
        if _has_display() and bound == "glfw":
            st.backend = "glfw"
            return st
        if chosen is None:
            st.reason = "no headless OpenGL backend works here: " + _summary(results)
            return st
        failure = _rebind(chosen)
        if failure:
            st.reason = ("mujoco was imported before labkit could choose an OpenGL backend, "
                         f"and switching it to {chosen} failed ({failure}). Restart the kernel "
                         "and import labkit before mujoco, or set MUJOCO_GL="
                         f"{chosen} before importing mujoco")
            return st
        st.backend, st.rebound = chosen, True
        return st

    if chosen is not None:
        conflict = _set_pyopengl(chosen)
        if conflict:
            st.reason = conflict
            return st
        os.environ["MUJOCO_GL"] = chosen
        st.backend = chosen
        return st
    if _has_display():
        st.backend = "glfw"  # MUJOCO_GL stays unset: MuJoCo's default, a hidden window
        return st
    if not candidates:
        st.reason = (f"PYOPENGL_PLATFORM={pyopengl!r} is set, which neither EGL nor OSMesa "
                     "can use, and there is no display")
    else:
        st.reason = "no headless OpenGL backend works here: " + _summary(results)
    return st


def _summary(results) -> str:
    return "; ".join(f"{r.backend}: {r.error}" for r in results) or "nothing was tried"


def ensure_configured() -> str | None:
    """Choose ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) before mujoco is imported.

    Idempotent and cheap after the first call. Returns :func:`backend`. Never raises
    because OpenGL is missing: that only matters once something renders
    (:func:`require`). See the module docstring for the rules.
    """
    global _state
    if _state is None:
        system = platform.system()
        if system == "Linux":
            _state = _configure_linux()
        else:
            # macOS / Windows: MuJoCo's defaults are right; force nothing.
            raw = os.environ.get("MUJOCO_GL")
            req = raw.strip().lower() if raw is not None else None
            if req in _DISABLED:
                _state = _State(None, raw, f"rendering is switched off by MUJOCO_GL={raw!r}")
            else:
                default = {"Darwin": "cgl", "Windows": "wgl"}.get(system, "glfw")
                _state = _State(req or default, raw)
    return _state.backend


def _reset_for_tests() -> None:
    """Forget the decision and the probe cache (tests only; env changes are not undone)."""
    global _state
    _state = None
    _probe_cache.clear()


def backend() -> str | None:
    """The backend rendering will use (``"egl"``, ``"osmesa"``, ``"glfw"``, ``"cgl"``,
    ``"wgl"``), or ``None`` when rendering is unavailable in this process."""
    return ensure_configured()


def renderer() -> str | None:
    """The GL renderer string of the chosen headless backend (e.g. ``"llvmpipe (...)"``,
    ``"NVIDIA A100/PCIe/SSE2"``), ``None`` when unknown (windowed backends, none)."""
    ensure_configured()
    res = _state.probes.get(_state.backend)
    return res.renderer if res is not None and res.ok else None


def is_software() -> bool:
    """True when frames are rasterised on the CPU (OSMesa, or EGL on Mesa llvmpipe).

    Read from the GL renderer string of the probe context, which uses the same device
    MuJoCo will use. Windowed backends (GLFW/CGL/WGL) report False: they normally sit on a
    desktop GPU driver. Used to pick the fast rendering preset automatically.
    """
    ensure_configured()
    res = _state.probes.get(_state.backend)
    return bool(res is not None and res.ok and res.software)


def info() -> dict:
    """What was decided and why, for diagnostics (``print(labkit.gl.info())``)."""
    ensure_configured()
    return {
        "backend": _state.backend,
        "software": is_software(),
        "renderer": renderer(),
        "requested": _state.requested,
        "reason": _state.reason,
        "mujoco_imported_first": _state.late,
        "rebound": _state.rebound,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM"),
        "probes": {k: vars(v) for k, v in _state.probes.items()},
    }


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
        if req in _DEBIAN_PACKAGES:
            lines.append(f"To use {req}, install it (Debian/Ubuntu): "
                         f"sudo apt-get install {_DEBIAN_PACKAGES[req]}")
        if req:
            working = [b for b in _PROBED if b != req and probe(b).ok]
    if working:
        lines.append(f"{working[0]} works on this machine: set MUJOCO_GL={working[0]} (or unset "
                     "MUJOCO_GL) before mujoco is imported; in a notebook, restart the kernel.")
    else:
        lines.append(install_hint())
    lines.append("Kinematics (labkit, mujoco.mj_kinematics) work without OpenGL.")
    raise GLUnavailableError("\n".join(lines))
