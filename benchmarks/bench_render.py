"""Offscreen rendering speed per OpenGL backend and quality preset.

    python benchmarks/bench_render.py [--frames 30] [--width 640 --height 480]

For every headless backend that works here (EGL, OSMesa) a child process is started
with ``MUJOCO_GL`` set to it (the backend is fixed per process when mujoco is
imported). The child renders the SO-ARM 101 and UR5e Menagerie scenes along a
sinusoidal joint trajectory with the ``fast`` and ``default`` presets, reusing one
context per case, and reports frames per second for the whole per-frame loop
(``mj_forward`` + scene update + render + pixel read-back) and the time to create the
context. The result is printed as a markdown table.

Models come from ``$MENAGERIE_ROOT`` (default ``<repo>/../shared/menagerie``) or, failing
that, from :func:`labkit.models.load_menagerie`.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
ROBOTS = {"SO-101": "robotstudio_so101", "UR5e": "universal_robots_ur5e"}
PRESETS = ("fast", "default")


def _load(name: str):
    import mujoco
    root = pathlib.Path(os.environ.get("MENAGERIE_ROOT", REPO.parent / "shared" / "menagerie"))
    path = root / name / "scene.xml"
    if path.is_file():
        return mujoco.MjModel.from_xml_path(str(path))
    from labkit.models import load_menagerie
    return load_menagerie(name)


def worker(args) -> None:
    """Runs in the child: MUJOCO_GL is already set by the parent."""
    import numpy as np

    from labkit import gl, render, trajectory
    if gl.backend() is None:
        print(json.dumps({"error": gl.info()["reason"]}))
        return
    for label, name in ROBOTS.items():
        model = _load(name)
        for preset in PRESETS:
            n = args.frames if preset == "fast" else max(5, args.frames // 3)
            traj = trajectory.sinusoid(0.6, np.linspace(0.2, 0.5, model.nq), n / 30, 30)
            t0 = time.perf_counter()
            r = render.RobotRenderer(model, args.width, args.height, preset=preset)
            t_ctx = time.perf_counter() - t0
            r.frame(traj)
            for q in traj[:3]:  # warm-up: shader compilation, texture upload
                r.render(q)
            t0 = time.perf_counter()
            for q in traj:
                img = r.render(q)
            dt = time.perf_counter() - t0
            r.close()
            print(json.dumps({"backend": gl.backend(), "renderer": gl.renderer(), "robot": label,
                              "preset": preset, "frames": n, "fps": n / dt,
                              "context_s": t_ctx, "std": float(img.std())}), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30, help="frames timed per fast case")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--backends", default="egl,osmesa", help="comma-separated backends to try")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args)
        return

    from labkit import gl
    rows, notes = [], []
    for backend in [b.strip() for b in args.backends.split(",") if b.strip()]:
        res = gl.probe(backend)
        if not res.ok:
            notes.append(f"{backend}: not available ({res.error})")
            continue
        env = {k: v for k, v in os.environ.items()
               if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "LABKIT_MODE")}
        env["MUJOCO_GL"] = backend
        cmd = [sys.executable, __file__, "--worker", "--frames", str(args.frames),
               "--width", str(args.width), "--height", str(args.height)]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
        got = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
        if proc.returncode != 0 or not got or "error" in got[0]:
            why = got[0].get("error") if got and "error" in got[0] else proc.stderr.strip()[-500:]
            notes.append(f"{backend}: benchmark failed ({why})")
            continue
        rows += got

    cpu = os.cpu_count()
    print(f"\nOffscreen rendering, {args.width}x{args.height}, {cpu} CPU cores "
          "(fps of mj_forward + scene update + render + read-back; context = creation time)\n")
    print("| backend | renderer | robot | preset | fps | context [s] |")
    print("|---|---|---|---|---:|---:|")
    for r in rows:
        print(f"| {r['backend']} | {r['renderer']} | {r['robot']} | {r['preset']} | "
              f"{r['fps']:.1f} | {r['context_s']:.2f} |")
    for note in notes:
        print(f"\n- {note}")


if __name__ == "__main__":
    main()
