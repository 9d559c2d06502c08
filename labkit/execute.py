"""Execute the lab's notebooks headless: HTML build, in-place refresh, setup-cell sync.

    python -m labkit.execute html [NOTEBOOK ...]     executed copies as HTML in build/html/
    python -m labkit.execute inplace [NOTEBOOK ...]  re-execute source notebooks, keep outputs
    python -m labkit.execute sync                    rewrite every source notebook's setup cell

Without NOTEBOOK arguments every notebook under ``notebooks/source`` is used, in
name order. Each notebook runs in its own directory with ``LABKIT_MODE=ci`` (small,
CPU-friendly renders) unless ``LABKIT_MODE`` is already set.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "notebooks" / "source"
SETUP_TAG = "setup"
#: Cells whose outputs (videos, large images) are dropped from the committed notebooks;
#: they still run under nbval and appear in the HTML build.
STRIP_TAG = "strip-output"


def source_notebooks() -> list[Path]:
    """Every source notebook of the course, sorted by assignment then name."""
    return sorted(p for p in SOURCE.glob("*/*.ipynb") if ".ipynb_checkpoints" not in p.parts)


def execute(path: Path, timeout: int = 600):
    """Run ``path`` top to bottom in a fresh kernel; returns ``(notebook, seconds, error)``."""
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(path, as_version=4)
    os.environ.setdefault("LABKIT_MODE", "ci")
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                            resources={"metadata": {"path": str(path.parent)}})
    start = time.perf_counter()
    error = None
    try:
        client.execute()
    except CellExecutionError as exc:
        error = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
    return nb, time.perf_counter() - start, error


def build_html(paths: list[Path], out_dir: Path) -> int:
    """Execute ``paths`` and write each as self-contained HTML; one summary line per notebook."""
    from nbconvert import HTMLExporter

    out_dir.mkdir(parents=True, exist_ok=True)
    exporter = HTMLExporter()
    failed = 0
    for path in paths:
        nb, seconds, error = execute(path)
        html, _ = exporter.from_notebook_node(nb)
        target = out_dir / f"{path.parent.name}__{path.stem}.html"
        target.write_text(html, encoding="utf-8")
        status = "ok    " if error is None else "FAILED"
        failed += error is not None
        line = f"{status} {seconds:6.1f} s  {path.relative_to(ROOT)} -> {target.relative_to(ROOT)}"
        print(line + (f"\n       {error}" if error else ""), flush=True)
    print(f"{len(paths) - failed} ok, {failed} failed; HTML in {out_dir.relative_to(ROOT)}/")
    return 1 if failed else 0


def refresh_in_place(paths: list[Path]) -> int:
    """Re-execute source notebooks and store their outputs (what nbval compares against).

    Outputs of cells tagged ``strip-output`` are dropped to keep the repository small.
    """
    import nbformat

    failed = 0
    for path in paths:
        nb, seconds, error = execute(path)
        if error:
            failed += 1
            print(f"FAILED {seconds:6.1f} s  {path.relative_to(ROOT)}: {error}")
            continue
        for cell in nb.cells:
            if STRIP_TAG in cell.get("metadata", {}).get("tags", []):
                cell.outputs = []
        nbformat.write(nb, path)
        print(f"ok     {seconds:6.1f} s  {path.relative_to(ROOT)}")
    return 1 if failed else 0


def sync_setup_cells(paths: list[Path]) -> int:
    """Make the setup cell (the first code cell, tagged ``setup``) of each notebook ``SETUP_CELL``."""
    import nbformat

    from labkit.notebook import SETUP_CELL

    changed = 0
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        cell = next((c for c in nb.cells if c.cell_type == "code"), None)
        if cell is None:
            continue
        tags = cell.metadata.setdefault("tags", [])
        for tag in (SETUP_TAG, "nbval-ignore-output"):
            if tag not in tags:
                tags.append(tag)
        if cell.source != SETUP_CELL:
            cell.source = SETUP_CELL
            changed += 1
        nbformat.write(nb, path)
    print(f"setup cell updated in {changed} of {len(paths)} notebooks")
    return 0


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in ("html", "inplace", "sync"):
        print(__doc__)
        return 2
    paths = [Path(a).resolve() for a in argv[1:]] or source_notebooks()
    if argv[0] == "html":
        return build_html(paths, ROOT / "build" / "html")
    if argv[0] == "inplace":
        return refresh_in_place(paths)
    return sync_setup_cells(paths)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
