"""Draw ``assets/colab-badge.png``, the "Open in Colab" badge of the notebooks and READMEs.

A local image, so the badge shows offline (in JupyterLab, in the HTML site, in a clone's
README) instead of a broken remote picture. The notebooks carry it as a cell attachment
(:func:`labkit.notebook.badge_attachment`): JupyterLab renders PNG attachments, not SVG.

    python tools/make_badge.py        # rewrites assets/colab-badge.png
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display needed
import matplotlib.pyplot as plt  # noqa: E402 - after the backend choice
from matplotlib.patches import FancyBboxPatch  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "assets" / "colab-badge.png"
WIDTH, HEIGHT, DPI = 117, 20, 200  # points of the usual badge; 200 dpi for sharp text


def draw(out: Path = OUT) -> Path:
    fig = plt.figure(figsize=(WIDTH / 72, HEIGHT / 72), dpi=DPI)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(0, WIDTH)
    ax.set_ylim(0, HEIGHT)
    ax.axis("off")
    split = 49
    ax.add_patch(FancyBboxPatch((0.5, 0.5), WIDTH - 1, HEIGHT - 1, boxstyle="round,pad=0,rounding_size=3",
                                facecolor="#555555", edgecolor="none"))
    ax.add_patch(FancyBboxPatch((split, 0.5), WIDTH - split - 0.5, HEIGHT - 1,
                                boxstyle="round,pad=0,rounding_size=3", facecolor="#F9AB00", edgecolor="none"))
    ax.add_patch(plt.Rectangle((split, 0.5), 4, HEIGHT - 1, facecolor="#F9AB00", edgecolor="none"))
    text = dict(fontsize=8.5, fontfamily="DejaVu Sans", va="center", ha="center", fontweight="bold")
    ax.text(split / 2, HEIGHT / 2, "Open in", color="white", **text)
    ax.text((split + WIDTH) / 2, HEIGHT / 2, "Colab", color="#222222", **text)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, transparent=True, metadata={"Software": None})
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(draw())
