"""How quick labkit.view feels: slider-to-picture latency in JupyterLab, and orbit frame rate.

    .venv/bin/python benchmarks/bench_view.py [--model robotstudio_so101] [--moves 30] [--seconds 4]

Runs JupyterLab (student mode) on a one-cell notebook ``view.show(<model>)`` and drives
it from headless Chromium with software WebGL (SwiftShader), as tests/test_view_browser.py
does. Measured in the page, with ``performance.now()``:

* slider latency: from a key press on a joint slider (dispatched in the page) to the
  first frame drawn with the new body poses. The round trip is the real one: slider
  widget -> kernel (``mj_kinematics``) -> body poses -> WebGL frame.
* orbit frame rate, two ways: a real mouse drag (Chrome DevTools input events, as fast
  as they can be sent) and the render loop alone (the camera turned by OrbitControls on
  every animation frame).
* the same orbit numbers on the static page (no kernel) of the same view.

Prints one line per figure and writes them to build/view/bench_view.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import nbformat  # noqa: E402

import test_browser as tb  # noqa: E402
import test_view_browser as tv  # noqa: E402

LATENCY = """
    const cell = arguments[0], moves = arguments[1], key = arguments[2];
    const el = cell.querySelector('.labkit-view'), v = el.labkitViewer;
    const handle = cell.querySelectorAll('.widget-slider .noUi-handle')[0];
    const out = [], trip = [];
    let arrived = 0;
    const setPoses = v.setPoses.bind(v);
    v.setPoses = (p) => { arrived = performance.now(); return setPoses(p); };
    for (let i = 0; i < moves; i++) {
        const seq = v.poseSeq;
        const t0 = performance.now();
        const got = new Promise((resolve, reject) => {
            const timer = setTimeout(() => reject(new Error('no new pose after 5 s')), 5000);
            const f = (e) => { if (e.detail.poseSeq > seq) { clearTimeout(timer);
                el.removeEventListener('labkit-view-render', f); resolve(e.detail.t); } };
            el.addEventListener('labkit-view-render', f);
        });
        handle.dispatchEvent(new KeyboardEvent('keydown', {key: i % 20 < 10 ? key : 'ArrowLeft', bubbles: true}));
        out.push((await got) - t0);
        trip.push(arrived - t0);
        await new Promise(r => setTimeout(r, 60));
    }
    v.setPoses = setPoses;
    return [out, trip];"""

RENDER_LOOP = """
    const v = arguments[0].querySelector('.labkit-view').labkitViewer, seconds = arguments[1];
    const c = v.controls, start = v.frames, t0 = performance.now();
    await new Promise(resolve => {
        const step = () => {
            if (performance.now() - t0 > 1000 * seconds) return resolve();
            // what a drag does: turn the camera about the target, OrbitControls updates
            const off = v.camera.position.clone().sub(c.target);
            const a = 0.02, x = off.x, y = off.y;
            off.x = Math.cos(a) * x - Math.sin(a) * y; off.y = Math.sin(a) * x + Math.cos(a) * y;
            v.camera.position.copy(c.target).add(off);
            c.update();
            requestAnimationFrame(step);
        };
        requestAnimationFrame(step);
    });
    return (v.frames - start) / ((performance.now() - t0) / 1000);"""

FRAMES = "const v = arguments[0].querySelector('.labkit-view').labkitViewer; return [v.frames, performance.now()];"


def drag_fps(driver, root, canvas, seconds: float) -> float:
    """Frames per second drawn while a real mouse drag orbits the view."""
    rect = driver.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.width, r.height];",
                                 canvas)
    x0, y0 = rect[0] + rect[2] / 2, rect[1] + rect[3] / 2
    send = lambda kind, x, **kw: driver.execute_cdp_cmd("Input.dispatchMouseEvent", dict(  # noqa: E731
        type=kind, x=x, y=y0, button="left", clickCount=1, **kw))
    send("mouseMoved", x0)
    send("mousePressed", x0, buttons=1)
    f0, t0 = driver.execute_script(FRAMES, root)
    end, i = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        i += 1
        send("mouseMoved", x0 + 120 * ((i // 60) % 2 and -1 or 1) * ((i % 60) / 60), buttons=1)
    f1, t1 = driver.execute_script(FRAMES, root)
    send("mouseReleased", x0, buttons=0)
    return (f1 - f0) / ((t1 - t0) / 1000)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="robotstudio_so101", help="Menagerie model name")
    ap.add_argument("--moves", type=int, default=30, help="slider moves to time")
    ap.add_argument("--seconds", type=float, default=4.0, help="seconds of orbiting per measurement")
    args = ap.parse_args(argv)

    from selenium.webdriver.common.by import By

    from labkit import execute

    results = {"model": args.model}
    source = (f"from labkit import view\nfrom labkit.models import load_menagerie\n"
              f"model = load_menagerie({args.model!r})\nv = view.show(model)\nv")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "lab"
        root.mkdir()
        nb = nbformat.v4.new_notebook()
        nb.cells = [nbformat.v4.new_code_cell(source)]
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nbformat.write(nb, root / "bench.ipynb")
        driver = tv.webgl_driver()
        try:
            results["webgl_renderer"] = driver.execute_script(
                "const g = document.createElement('canvas').getContext('webgl2');"
                "const e = g.getExtension('WEBGL_debug_renderer_info');"
                "return g.getParameter(e ? e.UNMASKED_RENDERER_WEBGL : g.RENDERER);")
            with tv.jupyterlab(root, tv.SHOTS / "bench-jupyter.log") as lab:
                tv.open_lab(driver, lab)
                wid, node = tv.run_notebook(driver, "bench.ipynb")
                cell = node.find_elements(By.CSS_SELECTOR, ".jp-Cell")[0]
                driver.execute_script("arguments[0].scrollIntoView({block: 'start'});", cell)
                ready = tb.js(driver, tv.WAIT_VIEWER, cell, timeout=120)
                assert ready is True, ready
                results["triangles"] = tb.js(driver, """
                    const v = arguments[0].querySelector('.labkit-view').labkitViewer; let n = 0;
                    v.world.traverse(o => { if (o.isMesh && o.geometry.index) n += o.geometry.index.count / 3; });
                    return n;""", cell)
                lat, trip = tb.js(driver, LATENCY, cell, args.moves, "ArrowRight", timeout=60 + 6 * args.moves)
                lat, trip = lat[2:], trip[2:]  # the first moves warm up the kernel's and the page's code
                results["slider_latency_ms"] = {"median": statistics.median(lat), "p90": sorted(lat)[int(0.9 * len(lat))],
                                                "max": max(lat), "n": len(lat),
                                                "kernel_round_trip_median": statistics.median(trip)}
                canvas = cell.find_element(By.CSS_SELECTOR, ".labkit-view canvas")
                results["lab_drag_fps"] = drag_fps(driver, cell, canvas, args.seconds)
                results["lab_render_loop_fps"] = tb.js(driver, RENDER_LOOP, cell, args.seconds, timeout=60)
                tv.shot(cell, "bench-lab")
            # the static page of the same view (what the HTML site shows)
            os.environ["LABKIT_MODE"] = "ci"
            executed, _, error = execute.execute(root / "bench.ipynb", timeout=600)
            assert error is None, error
            page = Path(tmp) / "bench.html"
            page.write_text(execute.page_exporter().from_notebook_node(executed)[0], encoding="utf-8")
            results["static_page_mb"] = page.stat().st_size / 1e6
            driver.get(page.as_uri())
            body = driver.find_element(By.TAG_NAME, "body")
            assert tb.js(driver, tv.WAIT_VIEWER, body, timeout=120) is True
            canvas = body.find_element(By.CSS_SELECTOR, ".labkit-view canvas")
            results["static_drag_fps"] = drag_fps(driver, body, canvas, args.seconds)
            results["static_render_loop_fps"] = tb.js(driver, RENDER_LOOP, body, args.seconds, timeout=60)
            tv.shot(body.find_element(By.CSS_SELECTOR, ".labkit-view"), "bench-static")
        finally:
            driver.quit()
    lat = results["slider_latency_ms"]
    results["load_average"] = os.getloadavg()
    print(f"load average of this machine (1, 5, 15 min): {' '.join(f'{x:.1f}' for x in results['load_average'])} "
          f"on {os.cpu_count()} CPUs")
    print(f"model {results['model']}: {results['triangles']:.0f} triangles drawn, WebGL: {results['webgl_renderer']}")
    print(f"slider -> new picture (JupyterLab): median {lat['median']:.1f} ms, p90 {lat['p90']:.1f} ms, "
          f"max {lat['max']:.1f} ms over {lat['n']} moves (poses back from the kernel after "
          f"{lat['kernel_round_trip_median']:.1f} ms, median)")
    print(f"orbit (JupyterLab): {results['lab_drag_fps']:.1f} fps dragging, "
          f"{results['lab_render_loop_fps']:.1f} fps render loop")
    print(f"orbit (static page, {results['static_page_mb']:.1f} MB): {results['static_drag_fps']:.1f} fps dragging, "
          f"{results['static_render_loop_fps']:.1f} fps render loop")
    out = tv.SHOTS / "bench_view.json"
    out.write_text(json.dumps(results, indent=2))
    print(f"written {out.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
