"""One frame rendered by MuJoCo in a child process: can MuJoCo render here, and with what?

:func:`run` starts ``python -m labkit.gl_probe`` with ``MUJOCO_GL`` (and friends) as
given, which imports mujoco, renders one 8x8 frame with ``mujoco.Renderer``, reads
``GL_RENDERER`` and prints one JSON line; so a broken driver can crash only the child.
A probe costs about 0.6 s, mostly ``import mujoco``. Results are kept per process, and
one that rendered also on disk (``gl-probe.json`` in :func:`labkit.cache.cache_dir`,
keyed by :data:`KEY_VARS`, the Python executable, the installed mujoco and the boot), so
later processes know in a few milliseconds. Failures are never stored: a library
installed afterwards is found at the next start. :mod:`labkit.gl` decides with it.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from labkit.cache import cache_dir

__all__ = ["ProbeResult", "run", "KEY_VARS"]

#: GL_RENDERER substrings of CPU rasterisers (Mesa, SwiftShader, Windows' fallback driver).
_SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer", "swiftshader",
                       "basic render driver")
_TIMEOUT_S = 20.0  # first EGL initialisation on some NVIDIA setups takes seconds
#: What a probe's outcome depends on besides the Python and mujoco installed (cache key).
KEY_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "MUJOCO_EGL_DEVICE_ID", "CUDA_VISIBLE_DEVICES",
            "DISPLAY", "WAYLAND_DISPLAY", "LD_LIBRARY_PATH")
#: One 8x8 frame without shadow map or multisampling: the cheapest real render.
_TINY_MJCF = ('<mujoco><visual><quality shadowsize="0" offsamples="0"/><global offwidth="8" '
              'offheight="8"/></visual><worldbody><light pos="0 0 1"/><geom size=".1"/>'
              '</worldbody></mujoco>')
_memory: dict[str, "ProbeResult"] = {}


@dataclass(frozen=True)
class ProbeResult:
    """One frame rendered (``ok``) or not by MuJoCo in a child process.

    ``backend``: MuJoCo's context (``"egl"``, ``"osmesa"``, ``"glfw"``...) or the value
    tried; ``renderer``/``vendor``/``version``: its GL strings; ``error``/``stage``
    (``"import"``, ``"disabled"``, ``"render"``): why not; ``seconds``: the child's wall
    time; ``cached``: read from disk.
    """

    backend: str
    ok: bool
    renderer: str | None = None
    vendor: str | None = None
    version: str | None = None
    error: str | None = None
    stage: str | None = None
    seconds: float = 0.0
    cached: bool = False

    @property
    def software(self) -> bool:
        """True when the context rasterises on the CPU (OSMesa always does)."""
        r = (self.renderer or "").lower()
        return self.backend == "osmesa" or any(s in r for s in _SOFTWARE_RENDERERS)


def _render_here() -> None:
    """The child: import mujoco as the environment says, render one frame, print one JSON line."""
    out: dict = {"ok": False}
    try:
        import mujoco  # the point of the child: this import binds MUJOCO_GL
    except Exception as exc:  # noqa: BLE001 - whatever MuJoCo or PyOpenGL raise at import
        out.update(stage="import", error=f"{type(exc).__name__}: {exc}")
        print(json.dumps(out), flush=True)
        return
    context = getattr(mujoco, "GLContext", None)  # absent when rendering is switched off
    name = context.__module__.removeprefix("mujoco.") if context else ""
    out["backend"] = name if name and "." not in name else None  # not MuJoCo's placeholder
    try:
        if context is None:
            out.update(stage="disabled", error="MuJoCo's rendering is switched off")
        else:
            model = mujoco.MjModel.from_xml_string(_TINY_MJCF)
            data = mujoco.MjData(model)
            mujoco.mj_forward(model, data)
            with mujoco.Renderer(model, 8, 8) as r:
                r.update_scene(data)
                r.render()
                from OpenGL import GL  # only after render(), which leaves the context current
                for key in ("vendor", "renderer", "version"):
                    raw = GL.glGetString(getattr(GL, f"GL_{key.upper()}"))
                    out[key] = raw.decode("utf-8", "replace") if raw else None
            out["ok"] = True
    except Exception as exc:  # noqa: BLE001 - a failed frame is a result, not a crash
        out.update(stage="render", error=f"{type(exc).__name__}: {exc}")
    print(json.dumps(out), flush=True)


def _key(env) -> str:
    spec = importlib.util.find_spec("mujoco")
    origin = (spec.origin if spec else None) or ""
    boot = Path("/proc/sys/kernel/random/boot_id")  # Linux: new at every boot
    try:
        stamp = os.stat(origin).st_mtime_ns  # changes when mujoco is reinstalled
    except OSError:
        stamp = 0
    parts = [sys.executable, origin, stamp, boot.read_text().strip() if boot.is_file() else "",
             platform.node(), *(env.get(k) for k in KEY_VARS)]
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:24]


def _disk() -> tuple[Path, dict]:
    path = cache_dir() / "gl-probe.json"
    try:
        entries = json.loads(path.read_text())
    except (OSError, ValueError):
        entries = {}
    return path, entries if isinstance(entries, dict) else {}


def _store(path: Path, entries: dict, key: str, res: ProbeResult) -> None:
    entries = {k: v for k, v in entries.items() if k != key} | {key: asdict(res)}
    tmp = path.with_name(f"{path.name}.{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(dict(list(entries.items())[-32:])))
        os.replace(tmp, path)  # atomic: a concurrent process never reads half a file
    except OSError:
        pass  # a read-only home only costs the next process a probe


def run(overrides: dict[str, str]) -> ProbeResult:
    """Let MuJoCo render in a child with this environment plus ``overrides``; cached."""
    env = {**os.environ, **overrides}
    key = _key(env)
    if key in _memory:
        return _memory[key]
    path, entries = _disk()
    try:
        res = ProbeResult(**{**entries[key], "cached": True})
    except (KeyError, TypeError):  # not stored, or stored by another labkit version
        env["PYTHONPATH"] = os.pathsep.join(  # so the child imports this very labkit
            filter(None, [str(Path(__file__).resolve().parents[1]), env.get("PYTHONPATH")]))
        t = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, "-m", "labkit.gl_probe"], env=env,
                                  capture_output=True, text=True, timeout=_TIMEOUT_S)
            lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
            tail = "".join(f": {x}" for x in proc.stderr.strip().splitlines()[-1:])
            d = json.loads(lines[-1]) if lines else {
                "error": f"probe process exited with status {proc.returncode}{tail}"}
        except (OSError, subprocess.SubprocessError, ValueError) as exc:
            d = {"error": f"probe process failed: {exc}"}
        res = ProbeResult(d.get("backend") or env.get("MUJOCO_GL", "").lower() or "default",
                          bool(d.get("ok")), d.get("renderer"), d.get("vendor"), d.get("version"),
                          d.get("error"), d.get("stage"), time.perf_counter() - t)
        if res.ok:  # failures are not stored: a library installed later is found
            _store(path, entries, key, res)
    _memory[key] = res
    return res


def forget() -> None:
    """Forget this process's probe results (the disk record stays)."""
    _memory.clear()


if __name__ == "__main__":
    _render_here()
