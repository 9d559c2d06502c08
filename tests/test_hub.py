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
import sysconfig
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
        exchange.chmod(0o1777)  # nbgrader's mode: every user writes in it, none renames another's folder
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


def _as(user, home, *cmd):
    """``cmd`` as ``user``: its exit status and output."""
    env = {k: v for k, v in os.environ.items() if k not in ("JUPYTER_CONFIG_DIR", "JUPYTER_DATA_DIR", "PYTHONPATH")}
    env.update(HOME=str(home), USER=user, LOGNAME=user)
    out = subprocess.run(["runuser", "-u", user, "--", *map(str, cmd)], cwd=home, env=env, capture_output=True,
                         text=True, timeout=120)
    return out.returncode, out.stdout + out.stderr


def student_python(base: Path, user: str, home: Path) -> str:
    """A Python with nbgrader that ``user`` can run.

    This interpreter when the student can reach it and its packages; else (a checkout in a
    home folder others cannot enter, or an interpreter under ``/root``) an environment in
    ``base`` made with a Python of the same version the student can run, holding a copy of
    this environment's packages (hard links where the file system allows: nothing is written
    twice, and the student reads them as they are)."""
    probe = "import sys, nbgrader; print('%d.%d' % sys.version_info[:2])"
    want = "%d.%d" % sys.version_info[:2]
    rc, out = _as(user, home, sys.executable, "-c", probe)
    if rc == 0 and out.split()[-1:] == [want]:
        return sys.executable
    version = f"python{want}"
    candidates = [getattr(sys, "_base_executable", ""), os.path.realpath(sys.executable),
                  f"/usr/bin/{version}", f"/usr/local/bin/{version}", shutil.which(version) or ""]
    runnable = [c for c in dict.fromkeys(candidates) if c and _as(user, home, c, "-c",
                                                                  "import sys; print('%d.%d' % sys.version_info[:2])")
                [1].split()[-1:] == [want]]
    if not runnable:
        pytest.skip(f"no Python {want} the student accounts can run (tried {', '.join(filter(None, candidates))}): "
                    "install one outside any private folder")
    env = base / "student-env"
    subprocess.run([runnable[0], "-m", "venv", "--without-pip", env], check=True, capture_output=True)
    [site] = env.glob("lib/python*/site-packages")
    shutil.rmtree(site)

    def link(src, dst):
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    shutil.copytree(sysconfig.get_paths()["purelib"], site, symlinks=True, copy_function=link)
    for folder in [env, *env.rglob("*")]:
        if folder.is_dir() and not folder.is_symlink():
            folder.chmod(0o755)
    rc, out = _as(user, home, env / "bin" / "python", "-c", probe)
    assert rc == 0 and out.split()[-1:] == [want], out
    return str(env / "bin" / "python")


def test_release_fetch_submit_collect_autograde_feedback(hub):
    base, exchange, root, (alice, bob) = hub
    nbg = [sys.executable, "-m", "nbgrader"]
    student_nbg = [student_python(base, alice, base / "home" / alice), "-m", "nbgrader"]
    course = [sys.executable, "-m", "labkit.course"]
    ex = [f"--Exchange.root={exchange}", f"--course={COURSE_ID}"]

    _run([*course, "release", "--course", root], REPO)
    _run([*nbg, "release_assignment", ASSIGNMENT], root)
    assert (exchange / COURSE_ID / "outbound" / ASSIGNMENT / "problems.ipynb").is_file()

    source = nbformat.read(root / "source" / ASSIGNMENT / "problems.ipynb", as_version=4)
    for user, variant in ((alice, "solution"), (bob, "degrees")):
        home = base / "home" / user
        _run([*student_nbg, "fetch_assignment", ASSIGNMENT, *ex], home, user, home)
        mine = home / ASSIGNMENT / "problems.ipynb"
        fetched = nbformat.read(mine, as_version=4)
        text = nbformat.writes(variants.make(variant, fetched, source))
        mine.write_text(text, encoding="utf-8")  # the student's work, in their own file
        shutil.chown(mine, user, user)
        _run([*student_nbg, "submit", ASSIGNMENT, *ex], home, user, home)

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
        _run([*student_nbg, "fetch_feedback", ASSIGNMENT, *ex], home, user, home)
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


# --------------------------------------------------------------------------- the exchange's modes and owners

@pytest.fixture
def accounts():
    """Two throwaway Unix accounts (names) and a world-readable folder for the test."""
    _need_root()
    if shutil.which("useradd") is None:
        pytest.skip("useradd (passwd) is needed to make the student accounts")
    base = Path(tempfile.mkdtemp(prefix="labkit-exchange-", dir="/tmp"))
    base.chmod(0o755)
    users = [f"lk{secrets.token_hex(3)}{s}" for s in "ab"]
    made = []
    try:
        for user in users:
            subprocess.run(["useradd", "--no-create-home", "--shell", "/bin/sh", user], check=True,
                           capture_output=True)
            made.append(user)
        yield base, users
    finally:
        for user in made:
            subprocess.run(["userdel", user], capture_output=True)
        shutil.rmtree(base, ignore_errors=True)


def _nbgrader_exchange(base: Path, groupshared: bool = False) -> tuple[Path, Path]:
    """An exchange with nbgrader's modes, as root's release_assignment leaves it."""
    root = base / "exchange"
    course = root / COURSE_ID
    for path, mode in ((root, 0o1777), (course, 0o2775 if groupshared else 0o755),
                       (course / "outbound", 0o2775 if groupshared else 0o755),
                       (course / "inbound", 0o2773 if groupshared else 0o2733)):
        path.mkdir(exist_ok=True)
        path.chmod(mode)
    return root, course


def test_the_exchange_is_refused_when_others_could_swap_its_folders_with_the_command_that_fixes_it(accounts):
    from labkit.course.exchange import exchange_problems

    base, (mallory, _) = accounts
    root, course = _nbgrader_exchange(base)

    def problems(**kw):
        return exchange_problems(root, COURSE_ID, {0}, "root", **kw)

    assert problems() == []
    for path, mode, fix in ((root, 0o777, f"sudo chmod 1777 {root}"), (course, 0o777, f"sudo chmod 0755 {course}"),
                            (course, 0o775, f"sudo chmod 0755 {course}"),
                            (course / "inbound", 0o2777, f"sudo chmod 0733 {course / 'inbound'}"),
                            (course / "inbound", 0o2737, f"sudo chmod 0733 {course / 'inbound'}"),
                            (course / "outbound", 0o777, f"sudo chmod 0755 {course / 'outbound'}"),
                            (base, 0o777, f"sudo chmod +t {base}")):
        before = path.stat().st_mode
        path.chmod(mode)
        try:
            [why] = problems()
            assert why.endswith(fix), why
        finally:
            path.chmod(before)
    for path in (root, course, course / "inbound"):
        shutil.chown(path, mallory)
        try:
            [why] = problems()
            assert f"belongs to {mallory}" in why and why.startswith(str(path)) and f"sudo chown root {path}" in why
        finally:
            shutil.chown(path, "root")
    # A course folder made by a student in a root without the sticky bit: a link, or her own folder.
    (course / "inbound").rename(base / "inbound")
    course.rename(base / "real")
    course.symlink_to(base / "real")
    assert any("is not a folder" in p for p in problems())
    course.unlink()
    (base / "real").rename(course)
    (base / "inbound").rename(course / "inbound")
    assert problems() == []
    # nbgrader's groupshared modes: the group may write too, only where it says so.
    shutil.rmtree(root)
    root, course = _nbgrader_exchange(base, groupshared=True)
    assert problems(groupshared=True) == []
    assert len(problems()) == 3


def _course_with_exchange(base: Path) -> tuple[Path, Path]:
    root, _ = _nbgrader_exchange(base)
    course_root = base / "course"
    (course_root / "source").mkdir(parents=True)
    shutil.copy(REPO / "notebooks" / "nbgrader_config.py", course_root / "nbgrader_config.py")
    with open(course_root / "nbgrader_config.py", "a", encoding="utf-8") as fh:
        fh.write(f"\nc.Exchange.root = {str(root)!r}\nc.CourseDirectory.course_id = {COURSE_ID!r}\n")
    shutil.copytree(REPO / "notebooks" / "source" / ASSIGNMENT, course_root / "source" / ASSIGNMENT)
    return root, course_root


def _submission(inbound: Path, student: str, when: str, owners: dict[str, str], text: str) -> Path:
    folder = inbound / f"{student}+{ASSIGNMENT}+{when}+{secrets.token_hex(4)}"
    folder.mkdir()
    shutil.chown(folder, owners.get(".", student))
    for name, data in (("problems.ipynb", text), ("timestamp.txt", when)):
        (folder / name).write_text(data, encoding="utf-8")
        shutil.chown(folder / name, owners.get(name, student))
    return folder


def test_collect_takes_a_folder_only_when_it_and_every_file_in_it_are_the_named_students(accounts):
    from labkit.course import Course
    from labkit.course.exchange import ExchangeUnsafe, collect_exchange

    base, (alice, bob) = accounts
    root, course_root = _course_with_exchange(base)
    inbound = root / COURSE_ID / "inbound"
    nb = nbformat.read(REPO / "notebooks" / "source" / ASSIGNMENT / "problems.ipynb", as_version=4)
    text = nbformat.writes(nb)
    when = "2026-12-01 10:00:00.000000 UTC"
    _submission(inbound, alice, when, {}, text)
    # Bob's folder is his, but the notebook in it was written by Alice (into a folder he left open).
    _submission(inbound, bob, when, {"problems.ipynb": alice}, text)
    # A folder of Alice's holding a file of Bob's, named newer.
    _submission(inbound, alice, "2026-12-01 11:00:00.000000 UTC", {"timestamp.txt": bob}, text)
    course = Course(course_root)
    got = collect_exchange(course, ASSIGNMENT, "problems")
    assert [p.student for p in got.placed] == [alice], got
    reasons = " | ".join(s.reason for s in got.skipped)
    assert f"holds files {bob} did not write: problems.ipynb (by {alice})" in reasons, reasons
    assert f"holds files {alice} did not write: timestamp.txt (by {bob})" in reasons, reasons
    # An exchange root without the sticky bit: nothing is collected, and the fix is named.
    root.chmod(0o777)
    with pytest.raises(ExchangeUnsafe, match=f"sudo chmod 1777 {root}"):
        collect_exchange(Course(course_root), ASSIGNMENT, "problems")
    out = subprocess.run([sys.executable, "-m", "labkit.course", "collect", "--exchange", "--course", course_root],
                         cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 1 and f"sudo chmod 1777 {root}" in out.stderr, out.stderr
