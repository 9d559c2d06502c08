"""Placeholder: headless OpenGL backend selection (filled in by the rendering work)."""


def ensure_configured():
    """Choose MUJOCO_GL before mujoco is imported. Safe to call many times."""
    return None
