"""Repository-wide pytest setup, loaded before any test or notebook is collected.

* Notebooks re-executed by nbval run in ``ci`` mode (small headless renders, no
  sliders) unless the caller chose a mode.
* When offline copies of the robot models sit beside the checkout
  (``../shared/menagerie``, ``../shared/so-arm100``), the model roots point there
  unless the environment already says otherwise; notebook kernels inherit them.
"""

import os
import pathlib

SHARED = pathlib.Path(__file__).resolve().parent.parent / "shared"

os.environ.setdefault("LABKIT_MODE", "ci")
if (SHARED / "menagerie").is_dir():
    os.environ.setdefault("MENAGERIE_ROOT", str(SHARED / "menagerie"))
if (SHARED / "so-arm100").is_dir():
    os.environ.setdefault("LABKIT_SO_ARM100_ROOT", str(SHARED / "so-arm100"))
