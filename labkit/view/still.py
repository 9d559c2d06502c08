"""Still images of a model, as PNG data URIs: what a view shows where the browser has no
WebGL (or runs no scripts). The pixels are :mod:`labkit.render`'s, drawn in the kernel."""

from __future__ import annotations

import base64
import io

import numpy as np

from labkit import render

__all__ = ["png_data_uri", "still"]


def png_data_uri(img: np.ndarray) -> str:
    """``data:image/png;base64,...`` of an image ``(H, W, 3)`` uint8 RGB (row 0 at the top)."""
    from PIL import Image  # heavy: a live view needs Pillow only where the browser has no WebGL

    buf = io.BytesIO()
    Image.fromarray(np.asarray(img, np.uint8)).save(buf, format="PNG", optimize=True)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def still(model, data, width: int, height: int) -> tuple[str | None, str | None]:
    """``(PNG data URI, None)`` of the model at ``data`` as labkit.render draws it (``width``
    x ``height`` px), or ``(None, why)`` where it cannot (no OpenGL in the kernel)."""
    try:
        return png_data_uri(render.render_image(model, data=data, width=width, height=height)), None
    except Exception as exc:  # noqa: BLE001 - no OpenGL here: the view says so instead
        return None, f"{type(exc).__name__}: {exc}"
