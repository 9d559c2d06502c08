"""Repository-wide pytest setup, loaded before any test or notebook is collected.

* Notebooks re-executed by nbval run in ``ci`` mode (small headless renders, no
  sliders) unless the caller chose a mode.
* When offline copies of the robot models sit beside the checkout
  (``../shared/menagerie``, ``../shared/so-arm100``), the model roots point there
  unless the environment already says otherwise; notebook kernels inherit them.
* The docstring examples (``--doctest-modules``, options in pyproject.toml) print with
  the notebooks' numpy options, so an example reads like a notebook cell; a printed
  ``-0.0000`` shows as ``0.0000`` (the sign of a 1e-17 residual depends on the BLAS).
"""

import os
import pathlib

import numpy as np
import pytest
from _pytest.doctest import DoctestItem

SHARED = pathlib.Path(__file__).resolve().parent.parent / "shared"

os.environ.setdefault("LABKIT_MODE", "ci")
if (SHARED / "menagerie").is_dir():
    os.environ.setdefault("MENAGERIE_ROOT", str(SHARED / "menagerie"))
if (SHARED / "so-arm100").is_dir():
    os.environ.setdefault("LABKIT_SO_ARM100_ROOT", str(SHARED / "so-arm100"))


@pytest.fixture(autouse=True)
def _notebook_print_options(request):
    """Docstring examples print as in a notebook (:func:`labkit.notebook.print_options`)."""
    if not isinstance(request.node, DoctestItem):
        yield
        return
    from labkit.notebook import print_options  # here: the model roots above come first

    options = print_options()
    digits, tiny = options["precision"], 0.5 * 10.0 ** -options["precision"]

    def unsigned_zero(x) -> str:  # -0.0000 prints as 0.0000: its sign depends on the BLAS
        return f"{0.0 if abs(x) < tiny else x: .{digits}f}"

    with np.printoptions(**options, formatter={"float": unsigned_zero}):
        yield
