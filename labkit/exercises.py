"""Optional exercises: worked derivations that a release can hand out as exercises instead.

The task notebooks have two kinds of student work. **Core exercises** ("your turn") are
nbgrader solution cells: every release turns them into ``# YOUR CODE HERE`` with a
self-check after them. **Optional exercises** are the lab's worked derivations (the SE(3)
exponential, the 3R screws read off the figure, URDF -> screws, ...): by default a release
shows them worked, exactly as the instructor's notebook does; the course can release some or
all of them as exercises instead, with their own instructions and self-check.

Marking, in the source notebook (cell metadata, set once by the author)::

    "labkit": {"optional_exercise": "<name>"}                    # the worked code
    "labkit": {"optional_exercise": "<name>", "show": "exercise"} # only in an exercise release
    "labkit": {"optional_exercise": "<name>", "show": "worked"}   # only in a worked release

The worked code cell holds the derivation between ``### BEGIN SOLUTION`` and
``### END SOLUTION`` (as many regions as needed), inside a function, so that a blank
exercise raises ``NotImplementedError`` only when called; code after the function calls it
through :func:`labkit.practice.or_labkit`, which falls back on labkit's own function (and
says so in one line) while the exercise is unfinished. ``show: "exercise"`` cells are the
instructions ("Your turn (optional) ...") and the self-check; ``show: "worked"`` cells are
text that only reads right next to the worked code. Names are ``t<task>_<what>``, e.g.
``t0_exp_se3``.

Choosing the level: one course setting in ``nbgrader_config.py``::

    c.OptionalExercises.release = "core"          # default: every optional exercise worked
    c.OptionalExercises.release = "all"           # every optional exercise as an exercise
    c.OptionalExercises.release = ["t0_exp_se3", "t4_columns_by_hand"]   # just these

(or, for one run, ``nbgrader generate_assignment lab2 --OptionalExercises.release=all``).
:class:`OptionalExercises` is the nbgrader preprocessor that applies it; :func:`configure`
puts it into ``GenerateAssignment.preprocessors`` before nbgrader's ``ClearSolutions``:

* released worked: the ``show: "exercise"`` cells are dropped and the solution markers are
  removed from the worked code (the code itself stays), so ``ClearSolutions`` leaves it;
* released as an exercise: the ``show: "worked"`` cells are dropped and the markers stay,
  so ``ClearSolutions`` replaces each region by ``# YOUR CODE HERE`` /
  ``raise NotImplementedError()``, as for the core exercises.

Cells without ``labkit.optional_exercise`` (all core exercises, all graded problems) are
never touched. ``python -m labkit.exercises notebooks/source/lab2`` lists the optional
exercises of a folder of source notebooks.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat
from nbconvert.preprocessors import Preprocessor
from traitlets import Bool, Enum, List, Unicode, Union, validate

__all__ = ["OptionalExercises", "configure", "catalogue", "LEVELS", "META_KEY"]

#: The two named levels of :attr:`OptionalExercises.release`.
LEVELS = ("core", "all")
#: The cell metadata key (under ``cell.metadata["labkit"]``) that marks an optional exercise.
META_KEY = "optional_exercise"
_NAME = re.compile(r"^t[0-9]+_[a-z0-9_]+$")
_BEGIN, _END = "### BEGIN SOLUTION", "### END SOLUTION"
_SHOW = ("exercise", "worked")


def _marking(cell) -> tuple[str | None, str | None]:
    """(name, show) of a cell's optional-exercise marking, or (None, None); bad marks raise."""
    meta = cell.get("metadata", {}).get("labkit", {})
    if not isinstance(meta, dict) or META_KEY not in meta:
        return None, None
    name, show = meta[META_KEY], meta.get("show")
    if not (isinstance(name, str) and _NAME.match(name)):
        raise ValueError(f"cell {cell.get('id')!r}: labkit.{META_KEY} must be a name like "
                         f"'t0_exp_se3' (t<task>_<lower-case words>), got {name!r}")
    if show is not None and show not in _SHOW:
        raise ValueError(f"cell {cell.get('id')!r} (optional exercise {name!r}): labkit.show must "
                         f"be 'exercise' or 'worked', got {show!r}")
    return name, show


def catalogue(cells) -> dict[str, dict]:
    """The optional exercises of a notebook's cells: ``{name: {"solution": [ids], "exercise":
    [ids], "worked": [ids]}}``, in notebook order. Raises ``ValueError`` on a bad marking or an
    exercise without a solution region."""
    out: dict[str, dict] = {}
    for cell in cells:
        name, show = _marking(cell)
        if name is None:
            continue
        entry = out.setdefault(name, {"solution": [], "exercise": [], "worked": []})
        if show is None:
            if _BEGIN not in cell.get("source", ""):
                raise ValueError(f"cell {cell.get('id')!r} of optional exercise {name!r} has no "
                                 f"'{_BEGIN}' region (mark the prompt and the self-check with "
                                 "show: 'exercise')")
            entry["solution"].append(cell.get("id"))
        else:
            entry[show].append(cell.get("id"))
    for name, entry in out.items():
        if not entry["solution"]:
            raise ValueError(f"optional exercise {name!r} has no worked code cell (a cell marked "
                             f"with it, without 'show', holding a '{_BEGIN}' region)")
    return out


def _strip_markers(source: str) -> str:
    """The source with every solution marker line removed and the solution kept."""
    return "\n".join(line for line in source.split("\n") if _BEGIN not in line and _END not in line)


class OptionalExercises(Preprocessor):
    """nbgrader ``GenerateAssignment`` preprocessor: release optional exercises worked or as
    exercises, as :attr:`release` says (see the module docstring for the marking)."""

    enabled = Bool(True, help="nbconvert runs a preprocessor only when enabled").tag(config=True)
    release = Union([Enum(LEVELS), List(Unicode())], default_value="core",
                    help="Which optional exercises a release hands out as exercises: 'core' "
                         "(none: all worked, the default), 'all', or a list of exercise names "
                         "(python -m labkit.exercises SOURCE_FOLDER lists them).").tag(config=True)

    @validate("release")
    def _check_release(self, proposal):
        value = proposal["value"]
        if isinstance(value, str):
            return value
        bad = [n for n in value if not _NAME.match(n)]
        if bad:
            raise ValueError(f"OptionalExercises.release: {bad} are not exercise names "
                             "(t<task>_<words>, e.g. 't0_exp_se3'), nor 'core' or 'all'")
        return list(value)

    def as_exercise(self, name: str) -> bool:
        """Whether optional exercise ``name`` is released as an exercise."""
        if self.release == "all":
            return True
        if self.release == "core":
            return False
        return name in self.release

    def preprocess(self, nb, resources):
        found = catalogue(nb.cells)
        kept = []
        for cell in nb.cells:
            name, show = _marking(cell)
            if name is None:
                kept.append(cell)
                continue
            exercise = self.as_exercise(name)
            if show == "exercise" and not exercise or show == "worked" and exercise:
                continue
            if show is None and not exercise:
                cell.source = _strip_markers(cell.source)
            kept.append(cell)
        nb.cells = kept
        if found:
            chosen = [n for n in found if self.as_exercise(n)]
            self.log.info("optional exercises released as exercises: %s; worked: %s",
                          ", ".join(chosen) or "none",
                          ", ".join(n for n in found if n not in chosen) or "none")
        return nb, resources


def configure(c) -> None:
    """Put :class:`OptionalExercises` into ``c.GenerateAssignment.preprocessors``, before
    nbgrader's ``ClearSolutions`` (nbgrader's default list when none is configured)."""
    # heavy: nbgrader loads its gradebook (SQLAlchemy); only nbgrader's own config calls this
    from nbgrader.converters import GenerateAssignment
    from nbgrader.preprocessors import ClearSolutions

    if "preprocessors" in c.GenerateAssignment:
        current = list(c.GenerateAssignment.preprocessors)
    else:
        current = list(GenerateAssignment.class_traits()["preprocessors"].default())
    if any(p is OptionalExercises or p == f"{__name__}.OptionalExercises" for p in current):
        return
    names = [p if isinstance(p, str) else f"{p.__module__}.{p.__name__}" for p in current]
    clear = f"{ClearSolutions.__module__}.{ClearSolutions.__name__}"
    at = next((k for k, n in enumerate(names) if n == clear or n.endswith(".ClearSolutions")), 0)
    current.insert(at, OptionalExercises)
    c.GenerateAssignment.preprocessors = current


def main(argv=None) -> int:
    """``python -m labkit.exercises FOLDER``: the optional exercises of its notebooks."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not Path(args[0]).is_dir():
        print("usage: python -m labkit.exercises SOURCE_FOLDER  (e.g. notebooks/source/lab2)")
        return 2
    for path in sorted(Path(args[0]).glob("*.ipynb")):
        for name, entry in catalogue(nbformat.read(path, as_version=4).cells).items():
            print(f"{name:<24}{path.name}  (cells {', '.join(entry['solution'])})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
