"""Worked derivations of Tasks 1 and 2, for the notebooks to show and compare with.

:func:`three_r_mjcf` is the MJCF of the 3R arm of MR Example 4.1 (Task 2.1);
:func:`urdf_screws` propagates a URDF joint path into space screws and home poses
(Task 1.2). They are labkit's own answers to those exercises, kept so that a notebook can
show a result without relying on the student's version.
"""

from __future__ import annotations

import numbers

import numpy as np

from labkit.lie import make_transform, rpy_to_matrix

__all__ = ["three_r_mjcf", "urdf_screws"]


def three_r_mjcf(L1: float = 1.0, L2: float = 1.0, wrist: str = "") -> str:
    """MJCF of the 3R arm of MR Example 4.1 (Task 2.1), body frames parallel to the world at
    home, site ``ee`` the tool frame; ``wrist``: MJCF text placed inside ``link3``. Lengths
    in metres, angles in the file in degrees."""
    for value, what in ((L1, "L1"), (L2, "L2")):
        if not (isinstance(value, numbers.Real) and np.isfinite(value) and value > 0):
            raise ValueError(f"{what} must be a positive length in metres, got {value!r}")
    if not isinstance(wrist, str):
        raise TypeError(f"wrist must be MJCF text (a str), got {type(wrist).__name__}")
    return f"""
<mujoco model="three_r">
  <compiler angle="degree"/>
  <visual>
    <global azimuth="120" elevation="-25"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 -1.5" size="3 3 0.05" rgba="0.2 0.3 0.4 1"/>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0  {L1} 0 0" size="0.05" rgba="0.85 0.55 0.15 1"/>
      <body name="link2" pos="{L1} 0 0">
        <joint name="joint2" type="hinge" axis="0 -1 0"/>
        <geom type="capsule" fromto="0 0 0  0 0 {-L2}" size="0.05" rgba="0.85 0.55 0.15 1"/>
        <body name="link3" pos="0 0 {-L2}">
          <joint name="joint3" type="hinge" axis="1 0 0"/>
          <geom type="cylinder" fromto="-0.07 0 0  0.07 0 0" size="0.07" rgba="0.2 0.3 0.8 1"/>
          <site name="ee" pos="0 0 0" euler="0 90 0" size="0.03" rgba="0.1 0.8 0.2 1"/>
          {wrist}
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def urdf_screws(joints):
    """Screws, home pose and link home poses of a URDF joint path (Task 1.2's propagation).

    ``joints``: :class:`~labkit.urdf.UrdfJoint` objects from the base outwards (e.g.
    ``robot.path("base_link", "gripper_link")``), revolute or prismatic. Returns
    ``(S_list (6, n), M (4, 4), {child link: home pose (4, 4)})`` in the base frame, metres.
    """
    T = np.eye(4)
    screws, homes = [], {}
    for joint in joints:
        T = T @ make_transform(rpy_to_matrix(joint.rpy), joint.xyz)
        axis = np.asarray(joint.axis, dtype=float)
        omega = T[:3, :3] @ (axis / np.linalg.norm(axis))
        if joint.type == "prismatic":
            screws.append(np.concatenate([np.zeros(3), omega]))
        else:
            screws.append(np.concatenate([omega, -np.cross(omega, T[:3, 3])]))
        homes[joint.child] = T.copy()
    if not screws:
        raise ValueError("joints is empty: pass the joints of a path, e.g. robot.path(base, tip)")
    return np.column_stack(screws), T, homes
