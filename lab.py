#!/usr/bin/env python3
"""One entry point for the lab: set up, run the lab, test, and the instructor's chores.

    python3 lab.py               set up (.venv, labkit, robot models) and open Jupyter on the
                                 students' notebooks (no display: prints the URL to open instead)
    python3 lab.py --headless [--solutions]
                                 set up, execute the students' notebooks (with --solutions: the
                                 instructor's, every page marked "instructor version") and write
                                 the HTML site to build/html/
    python3 lab.py test          set up with the test tools and run the whole test suite
    python3 lab.py setup         set up the instructor's environment (labkit, nbgrader, the test
                                 tools) and say what was installed; runs nothing else
    python3 lab.py COMMAND ...   the instructor's commands (release, roster, collect, autograde,
                                 status, export, feedback, formgrader): `python3 lab.py --commands`
    python3 lab.py sync-notebooks   rewrite the setup cell and Colab badge of every source notebook
    python3 lab.py publish DEST     write the student repository (no solutions, no hidden tests) to DEST

The set-up and the student commands are student/lab.py's, the student repository's own
lab.py (labkit.publish copies it there). Only the standard library is used here: this
file runs before anything is installed. It needs Python 3.11 or newer and pip;
everything else goes into ./.venv.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
#: What `setup` reports the versions of.
KEY_PACKAGES = ("labkit", "nbgrader", "jupyterlab", "nbclient", "nbformat", "mujoco", "numpy", "pytest")


def _student_launcher():
    """student/lab.py as a module (a file by path: nothing is installed yet)."""
    spec = importlib.util.spec_from_file_location("student_lab", ROOT / "student" / "lab.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


launcher = _student_launcher()
repo = launcher.Repo(ROOT)
say, ensure_env, PY = launcher.say, repo.ensure_env, repo.py


def run(cmd: list, **kw) -> int:
    return subprocess.call([str(c) for c in cmd], **kw)


def main(argv: list[str]) -> int:
    cmd = argv[0] if argv else "lab"
    if cmd in ("-h", "--help", "help"):
        print(__doc__)
        return 0
    if cmd == "setup":
        ensure_env("test")
        say(f"environment ready: {repo.venv}")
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
    rc = launcher.student_command(repo, argv)
    if rc is not None:
        return rc
    # Any other command is the instructor's: labkit.course knows them (and says if not), with
    # their options in any order.
    ensure_env("test")
    if cmd == "--commands":
        return run([PY, "-m", "labkit.course", "--help"], cwd=ROOT)
    return course_command(argv)


def course_command(argv: list[str]) -> int:
    """``python -m labkit.course ARGV`` in the checkout. On Unix this process becomes it (exec),
    so the pid the instructor sees is the command's own: a signal to it (Ctrl-C, kill, kill -9)
    stops the command and, with it, everything the command started, instead of leaving it
    running behind a killed lab.py."""
    cmd = [str(PY), "-m", "labkit.course", *argv]
    if os.name != "posix":
        return run(cmd, cwd=ROOT)
    sys.stdout.flush()
    sys.stderr.flush()
    os.chdir(ROOT)
    os.execv(cmd[0], cmd)
    return 1  # not reached


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
