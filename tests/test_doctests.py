"""The docstrings of the modules a student or TA reads first: examples, whole summaries.

The examples themselves run as pytest doctest items (``--doctest-modules`` in
pyproject.toml, printed with the notebooks' numpy options by the fixture in the root
conftest.py), so plain ``pytest --doctest-modules labkit`` checks them too. Here: that
those modules keep examples at all, and that no docstring's summary was cut short.
"""

from __future__ import annotations

import doctest
import inspect
import pkgutil
import re
import subprocess
import sys
from pathlib import Path

import pytest

import labkit
from labkit import chain, lie, robots, sim, urdf

REPO = Path(__file__).resolve().parents[1]
READ_FIRST = [lie, chain, robots, urdf, sim]


@pytest.mark.parametrize("module", READ_FIRST, ids=lambda m: m.__name__)
def test_module_has_examples(module):
    tests = [t for t in doctest.DocTestFinder().find(module) if t.examples]
    assert tests, f"{module.__name__} has no docstring examples"


#: Docstrings known to be cut short whose fix travels with them to another module; each
#: entry must still exist (else delete it here).
KNOWN_CUT: set[str] = set()


def _docstrings():
    for info in pkgutil.walk_packages(labkit.__path__, "labkit."):
        if info.name.endswith(".__main__"):
            continue  # a program, not a module of functions
        module = __import__(info.name, fromlist=["_"])
        for name, obj in inspect.getmembers(module, lambda o: inspect.isfunction(o) or inspect.isclass(o)):
            if getattr(obj, "__module__", None) == module.__name__ and obj.__doc__:
                yield f"{module.__name__}.{name}", inspect.cleandoc(obj.__doc__)


def test_summaries_are_whole_sentences():
    """A summary (the first paragraph) that runs straight into an example was cut short."""
    cut, seen = [], set()
    for name, doc in _docstrings():
        seen.add(name)
        summary = doc.split("\n\n", 1)[0].strip()
        if name not in KNOWN_CUT and (">>>" in summary or not re.search(r"[.:)`;!?\]]$", summary)):
            cut.append(f"{name}: ...{summary[-60:]!r}")
    assert not cut, "docstring summaries cut short:\n" + "\n".join(cut)
    assert KNOWN_CUT <= seen, f"gone, remove from KNOWN_CUT: {sorted(KNOWN_CUT - seen)}"


@pytest.mark.slow
def test_plain_pytest_doctest_modules_passes():
    """What a reader types: pytest's own doctest runner on the package, nothing else."""
    proc = subprocess.run([sys.executable, "-m", "pytest", "--doctest-modules", "labkit/lie.py",
                           "labkit/chain.py", "-q", "-p", "no:cacheprovider", "-o", "addopts="],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
