#!/usr/bin/env python3
"""One entry point for Lab 2: set up, run the lab, test, and the instructor's grading chores.

    python3 lab.py               set up (.venv, labkit, robot models) and open Jupyter on the lab
                                 (no display: prints the URL to open instead of starting a browser)
    python3 lab.py --headless    set up, execute every notebook, write the HTML site to build/html/
    python3 lab.py test          set up with the test tools and run the whole test suite
    python3 lab.py setup         set up the instructor's environment (labkit, nbgrader, the test
                                 tools) and say what was installed; runs nothing else
    python3 lab.py COMMAND ...   the instructor's commands (release, roster, collect, autograde,
                                 status, export, feedback, formgrader): `python3 lab.py --commands`
    python3 lab.py sync-notebooks   rewrite the setup cell of every source notebook
    python3 lab.py publish DEST     write the student repository (no solutions, no hidden tests) to DEST

Only the standard library is used here: this file runs before anything is installed.
It needs Python 3.11 or newer and pip; everything else goes into ./.venv.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / ("python.exe" if os.name == "nt" else "python")
#: This file's own commands; any other is the instructor's, forwarded to labkit.course.
OWN_COMMANDS = {"lab", "--headless", "test", "setup", "publish", "sync-notebooks", "-h", "--help", "help"}
#: What `setup` reports the versions of.
KEY_PACKAGES = ("labkit", "nbgrader", "jupyterlab", "nbclient", "nbformat", "mujoco", "numpy", "pytest")


def say(msg: str) -> None:
    print(f"[lab] {msg}", flush=True)


def run(cmd: list, **kw) -> int:
    return subprocess.call([str(c) for c in cmd], **kw)


def ensure_env(extras: str) -> None:
    """Create .venv and install labkit with ``extras``; skipped when already up to date."""
    if sys.version_info < (3, 11):
        sys.exit(f"[lab] Python 3.11 or newer is needed, this is {sys.version.split()[0]}")
    if not PY.exists():
        say(f"creating virtual environment {VENV.relative_to(ROOT)}/")
        venv.EnvBuilder(with_pip=True).create(VENV)
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    # The test extra includes the notebook one, so either stamp will do for notebooks.
    covering = ["test"] if extras == "test" else [extras, "test"]
    if any((VENV / f".labkit-{e}").is_file() and (VENV / f".labkit-{e}").read_text() == digest
           for e in covering):
        return
    stamp = VENV / f".labkit-{extras}"
    say(f"installing labkit[{extras}] and its dependencies into {VENV.relative_to(ROOT)}/ (once; a few "
        "minutes; `python3 lab.py setup` does only this)")
    run([PY, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--upgrade", "pip"])
    rc = run([PY, "-m", "pip", "install", "-q", "--disable-pip-version-check", "-e", f".[{extras}]"],
             cwd=ROOT)
    if rc != 0:
        sys.exit(f"[lab] pip install failed (exit {rc}); see the messages above")
    stamp.write_text(digest)


def fetch_models() -> None:
    """Download (or locate) the robot models once, so the notebooks start offline-ready."""
    rc = run([PY, "-m", "labkit.models", "prefetch"], cwd=ROOT)
    if rc != 0:
        sys.exit("[lab] the robot models could not be had; the message above says how to fix it")


def has_display() -> bool:
    """False on Linux without an X or Wayland display (a server, a container, ssh)."""
    if not sys.platform.startswith("linux"):
        return True  # macOS and Windows always have a desktop to open a browser on
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port() -> int:
    """A TCP port on localhost that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_server(url: str, proc: subprocess.Popen, timeout: float = 120) -> bool:
    """Poll ``url`` until it answers; False if ``proc`` exits or ``timeout`` s pass first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return True
        except OSError:
            time.sleep(0.5)
    return False


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def open_lab(notebook_dir: Path) -> int:
    """Run Jupyter Lab on ``notebook_dir``: in a browser, or, with no display, print the URL."""
    cmd = [BIN / "jupyter", "lab", "--notebook-dir", notebook_dir]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # containers and CI run as root; Jupyter refuses without it
    if has_display():
        say(f"opening Jupyter Lab on {notebook_dir.relative_to(ROOT)} (Ctrl-C to stop)")
        return run(cmd, cwd=ROOT)
    # Jupyter would try a text-mode browser or none; choose port and token ourselves so
    # the one line that matters can be printed once the server answers.
    port, token = free_port(), secrets.token_urlsafe(24)
    url = f"http://127.0.0.1:{port}/lab?token={token}"
    say("no display found (DISPLAY and WAYLAND_DISPLAY are unset), so no browser is opened; "
        "starting Jupyter Lab ...")
    signal.signal(signal.SIGTERM, _interrupt)  # a killed lab.py must not leave Jupyter running
    proc = subprocess.Popen([str(c) for c in cmd] + [
        "--no-browser", f"--port={port}", "--ServerApp.port_retries=0", "--ServerApp.ip=127.0.0.1",
        f"--IdentityProvider.token={token}"], cwd=ROOT)
    try:
        if wait_for_server(f"http://127.0.0.1:{port}/api/status?token={token}", proc):
            say(f"Jupyter Lab is running on {notebook_dir.relative_to(ROOT)}. Open this URL in a browser:\n\n"
                f"    {url}\n\n"
                f"  From another computer, forward the port first: ssh -L {port}:127.0.0.1:{port} <this machine>, "
                "then open the same URL there. Ctrl-C stops Jupyter.")
        elif proc.poll() is None:
            say(f"Jupyter Lab has not answered yet; when it does, open {url}")
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        return proc.wait()


def main(argv: list[str]) -> int:
    cmd = argv[0] if argv else "lab"
    if cmd in ("-h", "--help", "help"):
        print(__doc__)
        return 0
    if cmd == "test":
        ensure_env("test")
        fetch_models()
        rc = run([PY, "-m", "pytest", *argv[1:]], cwd=ROOT)
        if rc == 5:  # pytest: no tests collected -- never a pass
            say("pytest collected no tests")
            return 1
        return rc
    if cmd == "setup":
        ensure_env("test")
        say(f"environment ready: {VENV}")
        return run([PY, "-c", "import importlib.metadata as m\n"
                    f"for n in {KEY_PACKAGES!r}:\n"
                    "    try: print(f'  {n} {m.version(n)}')\n"
                    "    except m.PackageNotFoundError: print(f'  {n} (not installed)')"], cwd=ROOT)
    if cmd == "publish":
        ensure_env("notebooks")
        return run([PY, "-m", "labkit.publish", *argv[1:]], cwd=ROOT)
    if cmd == "sync-notebooks":
        ensure_env("notebooks")
        return run([PY, "-m", "labkit.execute", "sync", *argv[1:]], cwd=ROOT)
    if cmd in ("lab", "--headless"):
        ensure_env("notebooks")
        fetch_models()
        if "--headless" in argv:
            return run([PY, "-m", "labkit.execute", "html", *[a for a in argv if a != "--headless"]],
                       cwd=ROOT)
        return open_lab(ROOT / "notebooks" / "release")
    if cmd not in OWN_COMMANDS:  # the instructor's commands: labkit.course knows them (and says if not)
        ensure_env("test")
        if cmd == "--commands":
            return run([PY, "-m", "labkit.course", "--help"], cwd=ROOT)
        return run([PY, "-m", "labkit.course", *argv], cwd=ROOT)
    print(__doc__)
    say(f"unknown command {cmd!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
