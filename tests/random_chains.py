"""Hypothesis strategies: random serial-chain URDFs that are physically valid.

1 to 8 joints, each revolute, continuous or prismatic about a random unit axis, placed at a
random offset and orientation from its parent; every link is a uniform box (random sides and
mass) whose inertia about its centre of mass is the box's, rotated by a random attitude, so
it is positive definite and meets the triangle inequality by construction.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
from hypothesis import strategies as st

import nsmc

JOINT_TYPES = ("revolute", "continuous", "prismatic")


def _box_inertia(mass: float, sides: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    x, y, z = sides
    principal = mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
    rot = _rotation(rpy)
    return rot @ principal @ rot.T


def _rotation(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _vec(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def chain_urdf(joints: list[dict]) -> str:
    """URDF text of a chain world -> base -> link1 ... linkN -> tool (fixed frame)."""
    parts = ['<?xml version="1.0"?>', '<robot name="random_chain">', '  <link name="base"/>']
    parent = "base"
    for i, j in enumerate(joints, start=1):
        limit = f'<limit lower="{-j["range"]:.6g}" upper="{j["range"]:.6g}" effort="1000" velocity="100"/>'
        if j["type"] == "continuous":
            limit = '<limit effort="1000" velocity="100"/>'
        inertia = _box_inertia(j["mass"], j["sides"], j["inertia_rpy"])
        parts += [
            f'  <joint name="joint{i}" type="{j["type"]}">',
            f'    <parent link="{parent}"/><child link="link{i}"/>',
            f'    <origin xyz="{_vec(j["offset"])}" rpy="{_vec(j["rpy"])}"/>',
            f'    <axis xyz="{_vec(j["axis"])}"/>',
            f"    {limit}",
            "  </joint>",
            f'  <link name="link{i}">',
            "    <inertial>",
            f'      <origin xyz="{_vec(j["com"])}"/>',
            f'      <mass value="{j["mass"]:.6g}"/>',
            f'      <inertia ixx="{inertia[0, 0]:.9g}" ixy="{inertia[0, 1]:.9g}" ixz="{inertia[0, 2]:.9g}" '
            f'iyy="{inertia[1, 1]:.9g}" iyz="{inertia[1, 2]:.9g}" izz="{inertia[2, 2]:.9g}"/>',
            "    </inertial>",
            "  </link>",
        ]
        parent = f"link{i}"
    parts += [
        '  <joint name="tool_mount" type="fixed">',
        f'    <parent link="{parent}"/><child link="tool"/>',
        '    <origin xyz="0 0 0.1"/>',
        "  </joint>",
        '  <link name="tool"/>',
        "</robot>",
    ]
    return "\n".join(parts) + "\n"


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


@st.composite
def joints(draw, min_joints: int = 1, max_joints: int = 8) -> list[dict]:
    """The joint list of a random chain (see chain_urdf).

    Hypothesis draws the joint types and one seed; the geometry and inertias come from a
    generator with that seed, so examples stay small and shrink on what matters (n, types).
    """
    types = draw(st.lists(st.sampled_from(JOINT_TYPES), min_size=min_joints, max_size=max_joints))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return [
        {
            "type": kind,
            "axis": _unit(rng),
            "offset": rng.uniform(-0.3, 0.3, 3),
            "rpy": rng.uniform(-np.pi, np.pi, 3),
            "range": rng.uniform(0.5, 3.0),
            "mass": rng.uniform(0.1, 5.0),
            "sides": rng.uniform(0.02, 0.4, 3),
            "com": rng.uniform(-0.1, 0.1, 3),
            "inertia_rpy": rng.uniform(-np.pi, np.pi, 3),
        }
        for kind in types
    ]


def load_chain(joint_list: list[dict]) -> nsmc.Robot:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "random_chain.urdf"
        path.write_text(chain_urdf(joint_list))
        return nsmc.load_robot(str(path))


def random_state(robot: nsmc.Robot, seed: int, speed: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, pin.neutral(robot.model), rng.uniform(-0.5, 0.5, robot.n))
    return q, rng.uniform(-speed, speed, robot.n)
