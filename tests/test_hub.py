"""The JupyterHub way, end to end on one machine: nbgrader's exchange in a local folder and
two local student accounts.

The instructor (this process, root) releases with ``nbgrader release_assignment``; each
student (a Unix user made for the test) runs ``nbgrader fetch_assignment`` and ``nbgrader
submit`` as themselves; the instructor runs ``nbgrader collect``, then the course's own
protected ``autograde`` and ``feedback`` (``python -m labkit.course``) and ``nbgrader
release_feedback``; each student's ``nbgrader fetch_feedback`` brings back a page with
their score. docs/instructors.md describes the same set-up for a real hub.
"""

from __future__ import annotations

import os
import pwd
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import nbformat
import pytest

from labkit.grading import sandbox
from labkit.grading.secret import SECRET_FILE, course_secret

REPO = Path(__file__).resolve().parents[1]
ASSIGNMENT = "lab2_problems"
COURSE_ID = "lab2-kinematics"
sys.path.insert(0, str(REPO / "tests" / "fixtures" / "submissions"))
import variants  # noqa: E402

pytestmark = pytest.mark.slow


def _need_root():
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        return
    if os.environ.get("CI"):
        pytest.fail("the hub test makes Unix users and must run as root in CI")
    pytest.skip("the hub test makes two Unix users: run it as root (it does in CI)")


@pytest.fixture
def hub():
    """A world-readable folder with the exchange, the course, and two student accounts."""
    _need_root()
    if shutil.which("useradd") is None or shutil.which("runuser") is None:
        pytest.skip("useradd/runuser (util-linux, passwd) are needed to make the student accounts")
    if sandbox.find() is None:
        pytest.skip(sandbox.why_not())
    base = Path(tempfile.mkdtemp(prefix="labkit-hub-", dir="/tmp"))
    base.chmod(0o755)
    users = [f"lk{secrets.token_hex(3)}{s}" for s in "ab"]
    made = []
    try:
        exchange = base / "exchange"
        exchange.mkdir()
        exchange.chmod(0o777)
        for user in users:
            home = base / "home" / user
            home.parent.mkdir(exist_ok=True)
            home.parent.chmod(0o755)
            subprocess.run(["useradd", "--create-home", "--home-dir", str(home), "--shell", "/bin/sh", user],
                           check=True, capture_output=True)
            made.append(user)
        root = base / "course"
        (root / "source").mkdir(parents=True)
        shutil.copy(REPO / "notebooks" / "nbgrader_config.py", root / "nbgrader_config.py")
        with open(root / "nbgrader_config.py", "a", encoding="utf-8") as fh:
            fh.write(f"\nc.Exchange.root = {str(exchange)!r}\n")
        shutil.copytree(REPO / "notebooks" / "source" / ASSIGNMENT, root / "source" / ASSIGNMENT)
        yield base, exchange, root, users
    finally:
        for user in made:
            subprocess.run(["userdel", "--remove", user], capture_output=True)
        shutil.rmtree(base, ignore_errors=True)


def _run(cmd, cwd, user=None, home=None):
    env = {k: v for k, v in os.environ.items() if k not in ("JUPYTER_CONFIG_DIR", "JUPYTER_DATA_DIR")}
    if user is not None:
        env.update(HOME=str(home), USER=user, LOGNAME=user, JUPYTER_RUNTIME_DIR=str(home / ".runtime"))
        cmd = ["runuser", "-u", user, "--", *cmd]
    out = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, f"{cmd} failed:\n{out.stdout}\n{out.stderr}"
    return out.stdout + out.stderr


def test_release_fetch_submit_collect_autograde_feedback(hub):
    base, exchange, root, (alice, bob) = hub
    nbg = [sys.executable, "-m", "nbgrader"]
    course = [sys.executable, "-m", "labkit.course"]
    ex = [f"--Exchange.root={exchange}", f"--course={COURSE_ID}"]

    _run([*course, "release", "--course", root], REPO)
    _run([*nbg, "release_assignment", ASSIGNMENT], root)
    assert (exchange / COURSE_ID / "outbound" / ASSIGNMENT / "problems.ipynb").is_file()

    source = nbformat.read(root / "source" / ASSIGNMENT / "problems.ipynb", as_version=4)
    for user, variant in ((alice, "solution"), (bob, "degrees")):
        home = base / "home" / user
        _run([*nbg, "fetch_assignment", ASSIGNMENT, *ex], home, user, home)
        mine = home / ASSIGNMENT / "problems.ipynb"
        fetched = nbformat.read(mine, as_version=4)
        text = nbformat.writes(variants.make(variant, fetched, source))
        mine.write_text(text, encoding="utf-8")  # the student's work, in their own file
        shutil.chown(mine, user, user)
        _run([*nbg, "submit", ASSIGNMENT, *ex], home, user, home)

    # The exchange's inbound folder is writable by every student. Alice links a file only the
    # instructor may read (the course's grading secret) into her submission, named as a
    # feedback page: nbgrader's collect would copy what the link points to, and
    # release_feedback hands out every *.html of a feedback folder.
    secret = course_secret(root).decode()
    [inbound] = (exchange / COURSE_ID / "inbound").glob(f"{alice}+{ASSIGNMENT}+*")
    _run(["ln", "-s", root / SECRET_FILE, inbound / "leak.html"], base, alice, base / "home" / alice)
    # She also claims to have submitted in 2000 ...
    _run(["sh", "-c", f"echo '2000-01-01 00:00:00.000000 UTC' > {inbound / 'timestamp.txt'}"], base, alice,
         base / "home" / alice)
    # ... and adds a newer submission whose notebook is a link to a file that never ends.
    later = exchange / COURSE_ID / "inbound" / f"{alice}+{ASSIGNMENT}+2099-01-01 00:00:00.000000 UTC+x"
    _run(["sh", "-c", f"mkdir '{later}' && ln -s /dev/zero '{later}/problems.ipynb'"], base, alice,
         base / "home" / alice)
    # Bob writes a blank notebook into a folder named for Alice, newer than hers.
    forged = exchange / COURSE_ID / "inbound" / f"{alice}+{ASSIGNMENT}+2098-01-01 00:00:00.000000 UTC+y"
    blank = root / "release" / ASSIGNMENT / "problems.ipynb"
    _run(["sh", "-c", f"mkdir '{forged}' && cp '{blank}' '{forged}/problems.ipynb'"], base, bob, base / "home" / bob)

    out = _run([*course, "collect", "--exchange", "--course", root], REPO)
    assert f"named for {alice} but written by {bob}" in out, out
    assert "problems.ipynb: a link, not followed" in out, out
    assert "left in the exchange: leak.html" in out, out
    assert "collected 2 submissions" in out, out
    mine = root / "submitted" / alice / ASSIGNMENT
    assert not (mine / "leak.html").exists()
    assert (mine / "problems.ipynb").read_bytes() == (inbound / "problems.ipynb").read_bytes()
    assert not (mine / "timestamp.txt").read_text().startswith("2000"), "the exchange's change time counts"
    for user in (alice, bob):
        assert (root / "submitted" / user / ASSIGNMENT / "submission_secret.txt").is_file()

    out = _run([*course, "autograde", "--course", root, "--jobs", "2"], REPO)
    assert "2 graded, 0 skipped, 0 not graded, of 2 submissions" in out, out
    _run([*course, "feedback", "--course", root], REPO)
    _run([*nbg, "release_feedback", ASSIGNMENT], root)

    scores = {}
    for user in (alice, bob):
        home = base / "home" / user
        _run([*nbg, "fetch_feedback", ASSIGNMENT, *ex], home, user, home)
        [page] = list((home / ASSIGNMENT / "feedback").rglob("problems.html"))
        assert pwd.getpwuid(page.stat().st_uid).pw_name in (user, "root")
        html = page.read_text(encoding="utf-8")
        scores[user] = next(line for line in html.splitlines() if "Score:" in line)
    assert "30.0 / 30.0" in scores[alice] and "22.0 / 30.0" in scores[bob], scores

    # The secret went nowhere a student reads, nor into the course's copies of the submission.
    readable = [exchange, base / "home" / alice, root / "submitted" / alice, root / "autograded" / alice,
                root / "feedback" / alice]
    leaked = [f for folder in readable for f in folder.rglob("*") if f.is_file() and not f.is_symlink()
              and secret in f.read_text(encoding="utf-8", errors="replace")]
    assert not leaked, leaked
