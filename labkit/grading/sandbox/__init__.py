"""Run a command in a bubblewrap sandbox: no network, a read-only view of the system, limits.

This package knows nothing about robots, notebooks or grading: it turns a command line
into one that runs under `bubblewrap <https://github.com/containers/bubblewrap>`_
(``bwrap``, Debian/Ubuntu package ``bubblewrap``) with

* new user, PID, IPC, UTS, cgroup and **network** namespaces (no network at all),
* a file system made of read-only binds of what the command needs (the system's
  ``/usr`` and libraries, the Python installation, a few named folders) plus writable
  scratch folders given by the caller; nothing else of the host is visible,
* a cleared environment (only the variables the caller passes),
* size-limited in-memory folders (``/tmp``, the home folder, ``/dev/shm``),
* per-process limits set with ``prlimit`` (util-linux): address space, CPU seconds,
  file size, and, as root without a cgroup, the number of processes,
* when the caller is root: the command runs as the unprivileged user ``nobody``
  (``setpriv``), so it cannot write even a file that happens to be mounted.

Limits of the **whole** sandbox (all its processes together: memory including its
in-memory files, number of processes) need a cgroup: :class:`Cgroup` makes one per
sandbox, with ``systemd-run --scope`` where systemd runs (``--user`` for an ordinary
user: no set-up on a cgroup v2 system with systemd's default delegation), else directly
in a writable cgroup v2 or v1 hierarchy (root). :func:`cgroup_support` says which one
works here and, if none, why (:func:`limits_warning`). :func:`make_scratch` makes the
folder a sandbox shares with its caller, size-limited where it can be.

Use :func:`find` to learn whether a sandbox can be had here; it returns None and
:data:`INSTALL_HINT` says what to install. Docker and Podman are not used: they
need a daemon or images that a teaching machine rarely has, and bubblewrap is a
single small package.

Submodules:

* :mod:`~labkit.grading.sandbox.limits` — :class:`Limits`, per process and for the whole sandbox;
* :mod:`~labkit.grading.sandbox.bwrap` — :class:`Sandbox` (the bubblewrap command line),
  :func:`find`, :func:`why_not`, :func:`model_paths`;
* :mod:`~labkit.grading.sandbox.cgroups` — :class:`Cgroup`, :func:`cgroup_support`,
  :func:`limits_warning` (whole-sandbox limits);
* :mod:`~labkit.grading.sandbox.scratch` — :class:`Scratch`, :func:`make_scratch`.
"""

from labkit.grading.sandbox.bwrap import INSTALL_HINT, NOBODY, Sandbox, SandboxError, find, model_paths, why_not
from labkit.grading.sandbox.cgroups import Cgroup, cgroup_support, limits_warning
from labkit.grading.sandbox.limits import Limits
from labkit.grading.sandbox.scratch import Scratch, make_scratch

__all__ = ["Limits", "Sandbox", "find", "why_not", "model_paths", "INSTALL_HINT", "NOBODY", "SandboxError",
           "Cgroup", "cgroup_support", "limits_warning", "make_scratch", "Scratch"]
