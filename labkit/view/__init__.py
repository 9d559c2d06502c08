"""A live 3D view of a MuJoCo model in the notebook: orbit it, drag its joints.

One call::

    from labkit import view
    v = view.show(model, data, trace="attachment_site")   # the cell's last line shows it
    v.theta = np.radians([0, -90, 90, 0, 0, 0])          # or drag the sliders

draws the model's own geoms and meshes (read from the ``MjModel``) with three.js in the
browser; the mouse orbits (left), pans (right) and zooms (wheel). Joint sliders (and
:attr:`View.theta`) set ``data.qpos``; MuJoCo's ``mj_kinematics`` runs in the kernel and
only the body poses (``data.xpos``/``data.xquat``, 28 bytes a body) go to the browser.
Optional: each joint's axis as an arrow on its line (``axes``: at the current
configuration these are the joint screws, MuJoCo's ``data.xanchor``/``data.xaxis``), site
frames (``sites``), the path of a site or body (``trace``) and twists the kernel computes
from ``theta`` (``twists``: e.g. the columns of a space Jacobian, drawn as screw axes).

Where it runs:

* JupyterLab, Notebook 7, VS Code: an anywidget widget (``mode.interactive()`` True).
* Colab: the same widget; :func:`show` turns on Colab's custom widget manager first.
* Headless runs (``LABKIT_MODE=ci``, nbclient/nbconvert, the HTML site): no widget (a
  headless executor would hang on it, jupyter/nbclient#312) but a self-contained HTML
  output: the viewer script inline, the scene, and the poses MuJoCo computed along a
  sweep of each joint, so the page still orbits and each slider still moves its joint
  with no kernel and no network. ``LABKIT_MODE=grading``: one line of text, nothing drawn.
* No WebGL: the view says so and shows a still image rendered by :mod:`labkit.render`.

Units: metres and radians in Python (the sliders show degrees for hinges); frames: MuJoCo's
world frame, z up.

The pieces, one module each:

* :mod:`labkit.view.views`: :class:`View` and :class:`Row`, made by :func:`show` and
  :func:`row`;
* :mod:`labkit.view.scene`: what the browser draws, read off the ``MjModel``
  (:func:`extract`, :class:`Scene`), and the body poses of one update (:func:`body_poses`);
* :mod:`labkit.view.widget`: the anywidget class of the live view, and Colab's widget manager;
* :mod:`labkit.view.page`: the self-contained static page (:func:`static_html`);
* :mod:`labkit.view.still`: the still image from :mod:`labkit.render` shown without WebGL;
* :mod:`labkit.view.assets`: the bundled viewer script (:func:`bundle`, :func:`vendor_info`).
"""

from labkit.view.assets import STATIC, bundle, vendor_info
from labkit.view.page import static_html
from labkit.view.scene import MAX_FACES, Scene, body_poses, check_data, extract, frame_of
from labkit.view.views import SAMPLES, Row, View, row, show

__all__ = ["View", "Row", "show", "row", "static_html", "bundle", "vendor_info", "MAX_FACES", "Scene", "extract",
           "body_poses", "frame_of", "SAMPLES", "STATIC", "check_data"]
