"""The viewer script the browser runs, as the labkit package ships it (``static/``).

``static/viewer.min.js`` is three.js and ``js/viewer.js`` bundled and minified into one
script (it defines ``window.labkitView``); ``static/VENDOR.json`` records what went into
it. Both the live widget and the static page carry this same script; nothing is fetched
at run time.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["STATIC", "bundle", "vendor_info"]

#: The folder of the shipped viewer files.
STATIC = Path(__file__).parent / "static"


def bundle() -> str:
    """The viewer script (three.js r187 and the viewer, minified): ``static/viewer.min.js``."""
    return (STATIC / "viewer.min.js").read_text(encoding="utf-8")


def vendor_info() -> dict:
    """What the bundle contains: three.js version, npm integrity, SHA-256 of the files."""
    return json.loads((STATIC / "VENDOR.json").read_text(encoding="utf-8"))
