"""A planar chain of equal links turning about z, written as a URDF for the tests."""

from __future__ import annotations

from pathlib import Path

from oc_imitation.kinematics.robot import Robot

URDF = """<?xml version="1.0"?>
<robot name="planar{n}">
  <link name="base"/>
  {links}
  <link name="hand"/>
  <joint name="hand_fixed" type="fixed"><parent link="l{n}"/><child link="hand"/>
    <origin xyz="{L} 0 0"/></joint>
</robot>"""
JOINT = """<link name="l{i}"><inertial><mass value="0.1"/>
    <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
  <joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>
    <origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>
    <limit lower="{lo}" upper="{hi}" velocity="5.0" effort="1.0"/></joint>"""


def planar_chain(folder: Path, n: int = 3, link: float = 0.1, lower: float = -3.1,
                 upper: float = 3.1) -> Robot:
    """``n`` links of ``link`` m in the plane z = 0, joints ``j1`` .. ``jn`` within
    [lower, upper] rad, end effector ``hand`` at the last link's tip."""
    links = "\n  ".join(JOINT.format(i=i, parent="base" if i == 1 else f"l{i - 1}",
                                     x=0.0 if i == 1 else link, lo=lower, hi=upper)
                         for i in range(1, n + 1))
    path = Path(folder) / f"planar{n}_{lower:g}_{upper:g}.urdf"
    path.write_text(URDF.format(n=n, links=links, L=link))
    return Robot.from_urdf(path, ["hand"])
