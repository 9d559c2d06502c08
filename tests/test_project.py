"""The project's wiring: the two README commands, CI, dependencies, what is committed."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_ci_runs_exactly_the_readme_test_command():
    ci = (REPO / ".ci" / "run").read_text()
    readme = (REPO / "README.md").read_text()
    assert "python3 lab.py test" in readme
    assert ci.strip().splitlines()[-1] == "exec python3 lab.py test"


def test_lab_entry_point_needs_only_the_standard_library():
    # Runs with whatever interpreter runs the tests, but with no site-packages at all.
    out = subprocess.run([sys.executable, "-S", "-I", str(REPO / "lab.py"), "--help"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "python3 lab.py test" in out.stdout


def test_dependencies_are_declared():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    runtime = " ".join(meta["dependencies"])
    for name in ("numpy", "mujoco", "mujoco-menagerie", "mediapy", "imageio-ffmpeg", "matplotlib"):
        assert name in runtime
    extras = meta["optional-dependencies"]
    assert any("modern_robotics" in d for d in extras["test"])
    assert not any("modern_robotics" in d for d in meta["dependencies"])
    assert any(d.startswith("nbgrader") for d in extras["grading"])


def test_labkit_never_imports_the_test_oracle():
    import ast

    for path in (REPO / "labkit").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] == "modern_robotics" for n in names), (
                f"{path.relative_to(REPO)} imports the test oracle")


def test_import_labkit_stays_light():
    code = "import sys, labkit, labkit.robots; print('mujoco' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["False", "False"], out.stderr


def test_no_robot_model_files_are_committed():
    try:
        files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                               timeout=30, check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    model_like = [f for f in files if f.lower().endswith((".stl", ".obj", ".dae", ".glb", ".urdf"))
                  or Path(f).name in ("so101_new_calib.xml", "so101.xml", "ur5e.xml")]
    assert model_like == []
