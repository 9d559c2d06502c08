"""Where the lab's robot models come from, and one clear error when they cannot be had.

Two sources:

* **MuJoCo Menagerie** (``robotstudio_so101``, ``universal_robots_ur5e``, ...) through the
  ``mujoco_menagerie`` package: each model is one small archive, downloaded on first use
  into its cache (``MENAGERIE_CACHE_DIR``, default ``~/.cache/mujoco_menagerie``) and read
  from there afterwards, offline. ``MENAGERIE_ROOT=/path/to/mujoco_menagerie`` points at
  a local copy in Menagerie's own layout instead (no download at all).
* the **SO-ARM 101 URDF** of TheRobotStudio/SO-ARM100 at a pinned commit: one file,
  downloaded once with ``pooch`` (its sha256 checked) into ``LABKIT_CACHE_DIR`` (default
  ``~/.cache/labkit``); ``LABKIT_SO_ARM100_ROOT=/path/to/SO-ARM100`` uses a local copy of
  the repository instead. Nothing is ever cloned.

When a model is neither cached nor available locally, a quick reachability probe
(DNS and a TCP connect, ~2.5 s) runs before any download, so an offline machine gets
one :class:`ModelUnavailableError` within seconds instead of a chain of retries.
Which models a lab needs is the lab's to say (``[models]`` in its ``lab.toml``, see
:mod:`labkit.lab_info`); :func:`prefetch` gets them all, ``python -m labkit.models prefetch``
from the command line. ``mujoco``, ``mujoco_menagerie`` and ``pooch`` are imported only
inside the functions that need them (see each import).
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import socket
import sys
import threading
import urllib.parse
import urllib.request

from labkit import gl, lab_info
from labkit.cache import cache_dir

__all__ = ["ModelUnavailableError", "menagerie_dir", "menagerie_xml", "load_menagerie",
           "so101_urdf_path", "cache_dir", "prefetch", "URDF_MODELS", "SO_ARM100_COMMIT",
           "SO101_URDF_SHA256"]

#: Commit of TheRobotStudio/SO-ARM100 whose ``Simulation/SO101/so101_new_calib.urdf`` the lab uses.
SO_ARM100_COMMIT = "fda892cba81032c46c40976a48c9ceadbf40a9ca"
#: sha256 of that file at that commit.
SO101_URDF_SHA256 = "3a65d2d35e68a8d2f0c2cc176d19b884506543c93ba72980145b80abe276022c"
_SO101_URDF_REL = "Simulation/SO101/so101_new_calib.urdf"
_SO_ARM100_RAW = "https://raw.githubusercontent.com/TheRobotStudio/SO-ARM100"

PROBE_TIMEOUT = 2.5  # seconds, for DNS and for the TCP connect each


class ModelUnavailableError(RuntimeError):
    """A robot model is neither cached nor available locally, and cannot be downloaded."""


# --------------------------------------------------------------------------- reachability

def _probe_target(url: str) -> tuple[str, int]:
    """The (host, port) a download of ``url`` would connect to first (its proxy, if one is set)."""
    parts = urllib.parse.urlsplit(url)
    proxy = urllib.request.getproxies().get(parts.scheme)
    if proxy and not urllib.request.proxy_bypass(parts.hostname or ""):
        pp = urllib.parse.urlsplit(proxy if "//" in proxy else "//" + proxy)
        return pp.hostname or "", pp.port or (443 if pp.scheme == "https" else 80)
    return parts.hostname or "", parts.port or (443 if parts.scheme == "https" else 80)


def _unreachable(url: str, timeout: float = PROBE_TIMEOUT) -> str | None:
    """``None`` when the host of ``url`` accepts a TCP connection, else why not (one line)."""
    if url.startswith("file:"):
        return None  # a local mirror: nothing to probe
    host, port = _probe_target(url)
    if not host:
        return f"{url!r} has no host name"
    # getaddrinfo has no timeout of its own; run it in a daemon thread and stop waiting.
    result: dict = {}

    def resolve():
        try:
            result["addrs"] = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        except OSError as exc:
            result["error"] = exc

    t = threading.Thread(target=resolve, daemon=True)
    t.start()
    t.join(timeout)
    if t.is_alive():
        return f"looking up {host} took longer than {timeout:g} s"
    if "error" in result:
        return f"cannot resolve {host} ({result['error']})"
    last = None
    for family, kind, proto, _, addr in result["addrs"][:3]:
        try:
            with socket.socket(family, kind, proto) as s:
                s.settimeout(timeout)
                s.connect(addr)
            return None
        except OSError as exc:
            last = exc
    return f"cannot connect to {host}:{port} ({last})"


# --------------------------------------------------------------------------- Menagerie

def _menagerie_advice(name: str, cache) -> str:
    return (f"Looked in the Menagerie cache {cache.dir} (MENAGERIE_CACHE_DIR overrides it); "
            f"MENAGERIE_ROOT is {'set to ' + str(cache.root) if cache.root else 'not set'}.\n"
            "Two ways out:\n"
            f"  1. go online once and call this again: the model is then cached and works offline;\n"
            f"  2. point MENAGERIE_ROOT at a local copy of MuJoCo Menagerie that contains {name}/, e.g.\n"
            "     MENAGERIE_ROOT=/path/to/mujoco_menagerie  (set it before Python starts, or in os.environ)")


def _robot(name: str):
    import mujoco_menagerie as mm  # in the functions that need it: ~0.1 s to import

    if not isinstance(name, str):
        raise TypeError(f"name must be a Menagerie model name (str), got {type(name).__name__}")
    try:
        return mm.get(name)
    except mm.UnknownRobotError as exc:
        # A wrong name, not a missing download: suggest names instead of network advice.
        similar = [n for n in mm.names() if name.lower() in n.lower()][:5]
        hint = f" Names containing {name!r}: {', '.join(similar)}." if similar else ""
        raise ModelUnavailableError(f"MuJoCo Menagerie has no model {name!r}: {exc}{hint} "
                                    "All names: mujoco_menagerie.names() (no network needed).") from None


def menagerie_dir(name: str) -> pathlib.Path:
    """The directory of Menagerie model ``name`` (e.g. ``"robotstudio_so101"``), downloading once.

    Order: ``$MENAGERIE_ROOT/<name>`` when ``MENAGERIE_ROOT`` is set; else the cached copy;
    else a download (after a quick reachability probe). Raises :class:`ModelUnavailableError`
    saying where it looked and how to get the model.
    """
    import mujoco_menagerie as mm  # see _robot

    robot = _robot(name)
    cache = mm.Cache()
    if cache.root is not None:
        path = cache.root / robot.name
        if not path.is_dir():
            raise ModelUnavailableError(f"Menagerie model {name!r}: {path} is not a directory.\n"
                                        + _menagerie_advice(name, cache))
        return path
    if cache.is_cached(robot):
        return cache.model_path(robot)
    url = f"{cache.base_url}/{robot.asset}"
    why = _unreachable(url)
    if why is not None:
        raise ModelUnavailableError(f"Menagerie model {name!r} is not cached and cannot be downloaded "
                                    f"from {url}: {why}.\n" + _menagerie_advice(name, cache))
    try:
        return cache.resolve(robot, progress=None)
    except mm.MenagerieError as exc:
        raise ModelUnavailableError(f"Menagerie model {name!r} could not be downloaded: {exc}.\n"
                                    + _menagerie_advice(name, cache)) from exc


def menagerie_xml(name: str, entry: str = "scene") -> pathlib.Path:
    """Path of an entry point's XML of Menagerie model ``name``.

    ``entry``: ``"scene"`` (robot + floor + light) or the robot file's name, e.g. ``"so101"``,
    ``"ur5e"``; ``None`` is the default scene. Unknown entries are a ``ValueError``.
    """
    import mujoco_menagerie as mm  # see _robot

    robot = _robot(name)
    try:
        ep = robot.entry(entry)
    except mm.UnknownEntryPointError as exc:
        raise ValueError(f"entry: {exc}") from None
    path = menagerie_dir(name) / ep.file
    if not path.is_file():
        raise ModelUnavailableError(f"Menagerie model {name!r} has no file {path}; the copy there is "
                                    "incomplete.\n" + _menagerie_advice(name, mm.Cache()))
    return path


def load_menagerie(name: str, entry: str = "scene"):
    """Compile Menagerie model ``name`` (entry point ``entry``) into a ``mujoco.MjModel``."""
    path = menagerie_xml(name, entry)
    gl.ensure_configured()
    import mujoco  # only now: MuJoCo binds its OpenGL backend at import, which gl chose above

    return mujoco.MjModel.from_xml_path(str(path))


# --------------------------------------------------------------------------- SO-ARM 101 URDF

def _so_arm100_advice(where: str) -> str:
    return (f"Looked in {where}.\n"
            "Two ways out:\n"
            "  1. go online once and call this again: the file is then cached and works offline;\n"
            "  2. point LABKIT_SO_ARM100_ROOT at a local copy of the SO-ARM100 repository, e.g.\n"
            "     LABKIT_SO_ARM100_ROOT=/path/to/SO-ARM100  (it must contain " + _SO101_URDF_REL + ")")


def so101_urdf_path() -> pathlib.Path:
    """Path of the SO-ARM 101 URDF ``so101_new_calib.urdf`` (kinematics only; no meshes).

    ``$LABKIT_SO_ARM100_ROOT/Simulation/SO101/so101_new_calib.urdf`` when that variable is
    set; else the copy in :func:`cache_dir`, downloaded once from raw GitHub at commit
    :data:`SO_ARM100_COMMIT` and checked against :data:`SO101_URDF_SHA256`.
    """
    root = os.environ.get("LABKIT_SO_ARM100_ROOT")
    if root:
        path = pathlib.Path(root).expanduser() / _SO101_URDF_REL
        if not path.is_file():
            raise ModelUnavailableError(f"LABKIT_SO_ARM100_ROOT={root} is set but {path} does not exist; "
                                        "the variable must name the root of the SO-ARM100 repository.\n"
                                        + _so_arm100_advice(str(path)))
        return path
    folder = cache_dir() / "so-arm100" / SO_ARM100_COMMIT
    path = folder / pathlib.PurePosixPath(_SO101_URDF_REL).name
    if path.is_file() and _sha256(path) == SO101_URDF_SHA256:
        return path
    url = f"{_SO_ARM100_RAW}/{SO_ARM100_COMMIT}/{_SO101_URDF_REL}"
    where = f"the labkit cache {folder} (LABKIT_CACHE_DIR overrides it); LABKIT_SO_ARM100_ROOT is not set"
    why = _unreachable(url)
    if why is not None:
        raise ModelUnavailableError(f"the SO-ARM 101 URDF is not cached and cannot be downloaded from "
                                    f"{url}: {why}.\n" + _so_arm100_advice(where))
    import pooch  # only for a download: it pulls in requests

    try:
        got = pooch.retrieve(url, known_hash=f"sha256:{SO101_URDF_SHA256}", fname=path.name,
                             path=folder, progressbar=False)
    except Exception as exc:  # network errors of requests, or pooch's hash mismatch (ValueError)
        raise ModelUnavailableError(f"the SO-ARM 101 URDF could not be downloaded from {url}: {exc}\n"
                                    + _so_arm100_advice(where)) from exc
    return pathlib.Path(got)


def _sha256(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


#: The URDFs a lab can list in its ``[models] urdf``, each with the function that finds it.
URDF_MODELS = {"so101": so101_urdf_path}


def prefetch(verbose: bool = True, lab: lab_info.Lab | None = None) -> dict[str, pathlib.Path]:
    """Make every model ``lab`` needs (default: :func:`labkit.lab_info.current`) available now:
    downloaded once, or found in the local copies.

    Returns ``{name: path}``. Raises :class:`ModelUnavailableError` for the first model
    that cannot be had, with the ways out in its message, and ValueError for a URDF name
    labkit does not know.
    """
    lab = lab or lab_info.current()
    unknown = sorted(set(lab.urdf_models) - set(URDF_MODELS))
    if unknown:
        raise ValueError(f"{lab.file}: [models].urdf names {unknown}, which labkit cannot fetch; "
                         f"known: {sorted(URDF_MODELS)}")
    found = {name: menagerie_dir(name) for name in lab.menagerie_models}
    found |= {f"{name} (URDF)": URDF_MODELS[name]() for name in lab.urdf_models}
    if verbose:
        for name, path in found.items():
            print(f"  model {name:<24} {path}")
    return found


def _main(argv: list[str]) -> int:
    if argv != ["prefetch"]:
        print("usage: python -m labkit.models prefetch   (the models of the lab's lab.toml)")
        return 2
    try:
        prefetch()
    except (ModelUnavailableError, lab_info.LabNotFoundError, ValueError) as exc:
        print(f"error: {exc}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
