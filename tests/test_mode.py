"""labkit.mode: LABKIT_MODE parsing."""

from __future__ import annotations

import pytest

from labkit import mode


@pytest.mark.parametrize("raw,expected", [(None, "student"), ("", "student"), ("CI", "ci"),
                                          (" grading ", "grading"), ("student", "student")])
def test_run_mode_values(monkeypatch, raw, expected):
    if raw is None:
        monkeypatch.delenv("LABKIT_MODE", raising=False)
    else:
        monkeypatch.setenv("LABKIT_MODE", raw)
    assert mode.run_mode() == expected


def test_unknown_mode_is_an_error(monkeypatch):
    monkeypatch.setenv("LABKIT_MODE", "grade")
    with pytest.raises(ValueError, match="LABKIT_MODE='grade'.*student, ci, grading"):
        mode.run_mode()


def test_interactive_only_for_students_in_a_kernel(monkeypatch):
    monkeypatch.setattr(mode, "in_notebook", lambda: True)
    monkeypatch.setattr(mode, "frontend_shows_widgets", lambda: True)
    monkeypatch.setenv("LABKIT_MODE", "student")
    assert mode.interactive() is True
    for other in ("ci", "grading"):
        monkeypatch.setenv("LABKIT_MODE", other)
        assert mode.interactive() is False
    monkeypatch.setenv("LABKIT_MODE", "student")
    monkeypatch.setattr(mode, "frontend_shows_widgets", lambda: False)
    assert mode.interactive() is False  # a headless executor (nbclient, nbconvert, papermill)
    monkeypatch.setattr(mode, "frontend_shows_widgets", lambda: True)
    monkeypatch.setattr(mode, "in_notebook", lambda: False)
    assert mode.interactive() is False


class _FakeKernel:
    """Just enough of ipykernel's Kernel: the parent message of the running request."""

    def __init__(self, content=None, allow_stdin=False):
        self._parent = {"header": {}, "content": content} if content is not None else {}
        self._allow_stdin = allow_stdin

    def get_parent(self, channel=None):
        return self._parent


@pytest.mark.parametrize("content,flag,expected", [
    ({"code": "", "allow_stdin": True}, False, True),    # JupyterLab, Notebook, VS Code, Colab
    ({"code": "", "allow_stdin": False}, True, False),   # nbclient, nbconvert, papermill, nbval
    (None, True, True),                                  # no parent message: the kernel's own flag
    (None, False, False),
])
def test_frontend_shows_widgets_reads_allow_stdin(monkeypatch, content, flag, expected):
    monkeypatch.setattr(mode, "_kernel", lambda: _FakeKernel(content, flag))
    assert mode.frontend_shows_widgets() is expected


def test_no_widgets_outside_a_kernel():
    assert mode.frontend_shows_widgets() is False


def test_not_in_notebook_under_pytest():
    assert mode.in_notebook() is False


def test_run_mode_is_a_mode_member_equal_to_its_string(monkeypatch):
    monkeypatch.setenv("LABKIT_MODE", "CI")
    assert mode.run_mode() is mode.Mode.CI and mode.run_mode() == "ci" and f"{mode.run_mode()}" == "ci"
    assert mode.MODES == ("student", "ci", "grading")
