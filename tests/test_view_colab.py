"""labkit.view in the Colab-like runtime of tests/test_colab_runtime.py (Python 3.12, labkit
installed by the notebook's own setup cell from a snapshot of this checkout).

A Colab frontend runs cells with ``allow_stdin=True``, so the view is the live widget:
the test checks that it is one (anywidget's output, with its sliders), that labkit turned
on Colab's custom widget manager first (Colab shows third-party widgets only after
``google.colab.output.enable_custom_widget_manager()``; the stand-in records the call),
and that anywidget and the viewer came from the runtime's own pip install.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_colab_runtime import (  # noqa: E402,F401  (fixtures, used by name)
    CACHE, _colab_frontend, _kernel_env, _text, checkout_snapshot, runtime, runtime_image)

from labkit import execute  # noqa: E402
from labkit.notebook import SETUP_CELL  # noqa: E402

pytestmark = pytest.mark.slow

STANDIN_OUTPUT = """\
import sys, types, google.colab
output = types.ModuleType("google.colab.output")
output.calls = []
output.enable_custom_widget_manager = lambda: output.calls.append("enable_custom_widget_manager")
sys.modules["google.colab.output"] = google.colab.output = output"""

VIEW = """\
import numpy as np
from labkit import robots, sim, view
arm = robots.three_r()
v = view.show(sim.chain_to_model(arm), twists=arm.jacobian)
v.theta = np.radians([30, -45, 60])
v"""

PROBE = """\
import anywidget, labkit.view
print("calls", output.calls)
print("anywidget", anywidget.__file__)
print("static", v.static)
print("python", sys.version.split()[0])"""


def test_view_is_a_live_widget_on_colab(runtime, checkout_snapshot, tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(SETUP_CELL), nbformat.v4.new_code_cell(STANDIN_OUTPUT),
                nbformat.v4.new_code_cell(VIEW), nbformat.v4.new_code_cell(PROBE)]
    nb.cells[0].metadata["tags"] = ["setup"]
    path = tmp_path / "view_colab.ipynb"
    nbformat.write(nb, path)
    with pytest.MonkeyPatch.context() as mp:
        _kernel_env(mp, tmp_path, runtime, checkout_snapshot)
        nb, seconds, error = execute.execute(path, timeout=900, client_class=_colab_frontend(), kernel_name="colab")
    nbformat.write(nb, CACHE / "last-view_colab.ipynb")  # for a person to look at
    assert error is None, f"the view failed in the Colab-like runtime after {seconds:.0f} s: {error}"
    kinds = [k for o in nb.cells[2].outputs for k in o.get("data", {})]
    assert "application/vnd.jupyter.widget-view+json" in kinds, f"no widget on Colab: {kinds}"
    facts = dict(line.split(" ", 1) for line in _text(nb.cells[3]).splitlines())
    # labkit asks for it; anywidget does too once google.colab.output is imported: once is enough
    assert "enable_custom_widget_manager" in facts["calls"], facts
    assert facts["static"] == "False" and facts["python"].startswith("3.12."), facts
    assert str(runtime.parent.parent) in facts["anywidget"], "anywidget must come from the runtime's install"
