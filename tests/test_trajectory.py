"""labkit.trajectory against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from labkit import trajectory


def test_interpolate_endpoints_and_straight_line():
    q0, q1 = np.array([0.1, -0.2, 0.3]), np.deg2rad([50, -20, -30])
    q = trajectory.interpolate(q0, q1, 60)
    assert q.shape == (60, 3)
    np.testing.assert_array_equal(q[0], q0)
    np.testing.assert_array_equal(q[-1], q1)
    steps = np.diff(q, axis=0)
    np.testing.assert_allclose(steps, np.broadcast_to((q1 - q0) / 59, steps.shape), atol=1e-15)


def test_interpolate_errors():
    with pytest.raises(ValueError, match="3 joint values but q1 has 2"):
        trajectory.interpolate([0, 0, 0], [1, 1], 5)
    with pytest.raises(ValueError, match=">= 2"):
        trajectory.interpolate([0], [1], 1)
    with pytest.raises(TypeError, match="integer"):
        trajectory.interpolate([0], [1], 2.5)
    with pytest.raises(ValueError, match="1-D"):
        trajectory.interpolate(np.zeros((2, 2)), np.zeros((2, 2)), 3)


def test_sinusoid_lab_task_2_2():
    # 45 deg on every joint, 0.2/0.3/0.4 Hz, 4 s at 30 fps = 120 frames
    q = trajectory.sinusoid(np.deg2rad(45), [0.2, 0.3, 0.4], 4.0, 30)
    assert q.shape == (120, 3)
    t = np.arange(120) / 30
    for i, f in enumerate([0.2, 0.3, 0.4]):
        np.testing.assert_allclose(q[:, i], np.deg2rad(45) * np.sin(2 * np.pi * f * t), atol=1e-15)
    assert np.abs(q).max() <= np.deg2rad(45) + 1e-15


def test_sinusoid_phase_offset_and_errors():
    q = trajectory.sinusoid([1.0, 2.0], 1.0, 1.0, 4, phases=[0, np.pi / 2], offsets=[0.5, 0.0])
    np.testing.assert_allclose(q, [[0.5, 2], [1.5, 0], [0.5, -2], [-0.5, 0]], atol=1e-12)
    with pytest.raises(ValueError, match="different joint counts"):
        trajectory.sinusoid([1, 2], [1, 2, 3], 1.0, 10)
    with pytest.raises(ValueError, match="duration"):
        trajectory.sinusoid(1, 1, -1.0, 10)
    with pytest.raises(ValueError, match="no frames"):
        trajectory.times(0.01, 10)
    with pytest.raises(ValueError, match="freqs"):
        trajectory.sinusoid(1, -1, 1.0, 10)
