"""Generated serial chains of n revolute joints, to measure how costs grow with n.

Each link is a uniform cylinder along its x axis (length ``length`` [m], radius ``radius``
[m], mass ``mass`` [kg]); every joint turns about z, so the chain moves in the horizontal
plane like the paper's arm (gravity does not load the joints) and any n is stable under the
same gains. The URDF is written to a real file and loaded by the ordinary loader, so it goes
through the same checks as every other robot.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from nsmc.errors import BadParameter
from nsmc.robots.robot import Robot, load_robot

#: Largest chain the generator makes (a guard against typos such as n = 3200).
MAX_JOINTS = 256


def chain_urdf(n: int, length: float = 0.3, radius: float = 0.03, mass: float = 1.0) -> str:
    """The URDF text of an n-joint chain ``chain<n>`` ending in a fixed frame ``tool``."""
    if not (isinstance(n, int) and 1 <= n <= MAX_JOINTS):
        raise BadParameter(f"a chain needs 1 to {MAX_JOINTS} joints, got {n!r}")
    if min(length, radius, mass) <= 0:
        raise BadParameter(f"chain length, radius and mass must be positive, got {length}, {radius}, {mass}")
    # uniform cylinder about its centre, axis along x: I_xx = m r²/2, I_yy = I_zz = m (3r² + l²)/12
    i_axial = mass * radius**2 / 2
    i_radial = mass * (3 * radius**2 + length**2) / 12
    lines = [f'<?xml version="1.0"?>\n<robot name="chain{n}">', '  <link name="world"/>']
    parent = "world"
    for i in range(1, n + 1):
        offset = 0.0 if i == 1 else length
        lines += [
            f'  <joint name="joint{i}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="link{i}"/>',
            f'    <origin xyz="{offset:g} 0 0"/>',
            '    <axis xyz="0 0 1"/>',
            '    <limit lower="-6.2832" upper="6.2832" effort="1000" velocity="10"/>',
            "  </joint>",
            f'  <link name="link{i}">',
            "    <inertial>",
            f'      <origin xyz="{length / 2:g} 0 0"/>',
            f'      <mass value="{mass:g}"/>',
            f'      <inertia ixx="{i_axial:.9g}" ixy="0" ixz="0" iyy="{i_radial:.9g}" iyz="0" izz="{i_radial:.9g}"/>',
            "    </inertial>",
            "  </link>",
        ]
        parent = f"link{i}"
    lines += [
        '  <joint name="tool_joint" type="fixed">',
        f'    <parent link="{parent}"/>',
        '    <child link="tool"/>',
        f'    <origin xyz="{length:g} 0 0"/>',
        "  </joint>",
        '  <link name="tool"/>',
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def write_chain(n: int, folder: Path | str | None = None, **link) -> Path:
    """Write ``chain<n>.urdf`` into ``folder`` (default: a fresh temporary folder); its path."""
    folder = Path(folder) if folder is not None else Path(tempfile.mkdtemp(prefix="nsmc_chain_"))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"chain{n}.urdf"
    path.write_text(chain_urdf(n, **link))
    return path


def chain_robot(n: int, folder: Path | str | None = None, **link) -> Robot:
    """An n-joint chain loaded as a Robot (end-effector frame ``tool``)."""
    return load_robot(write_chain(n, folder, **link), ee_frame="tool")
