"""MJCF files as nsmc loads them against MuJoCo compiling the same files.

For each file: does nsmc load it (else its one-line refusal), and the worst relative difference
of the mass matrix M(q) and of the bias forces C(q, v) v + g(q) between Pinocchio (the robot
nsmc built) and MuJoCo over 20 random states. Needs ``mujoco`` (the ``peers`` or ``test``
extra). Run by hand on the files of pip packages, e.g.

    python tools/mjcf_crosscheck.py path/to/dm_control/suite/*.xml

docs/robots.md ("Robot files") reports what it printed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin


def mujoco_configuration(model: pin.Model, q_pin: np.ndarray) -> np.ndarray:
    """Pinocchio's q in MuJoCo's order: a ball joint's quaternion (x, y, z, w) -> (w, x, y, z)."""
    q = q_pin.copy()
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.shortname() == "JointModelSpherical":
            x, y, z, w = q_pin[joint.idx_q : joint.idx_q + 4]
            q[joint.idx_q : joint.idx_q + 4] = [w, x, y, z]
    return q


def dynamics_gap(robot, path: Path, seed: int = 0, states: int = 20) -> tuple[float, float]:
    """Worst relative difference of M(q) and of the bias forces between Pinocchio (``robot``,
    as nsmc loaded it) and MuJoCo (compiling ``path``), over ``states`` random states."""
    import mujoco

    mj = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(mj)
    model, pdata = robot.model, robot.model.createData()
    if (mj.nq, mj.nv) != (model.nq, model.nv):
        raise ValueError(f"sizes differ: MuJoCo nq, nv = {mj.nq}, {mj.nv}; Pinocchio {model.nq}, {model.nv}")
    rng = np.random.default_rng(seed)
    worst_m = worst_b = 0.0
    for _ in range(states):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.uniform(-2, 2, model.nv)
        data.qpos[:], data.qvel[:] = mujoco_configuration(model, q), v
        mujoco.mj_forward(mj, data)
        M_mj = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, data, M_mj)
        M = pin.crba(model, pdata, q)
        M = np.triu(M) + np.triu(M, 1).T
        bias = pin.rnea(model, pdata, q, v, np.zeros(model.nv))
        worst_m = max(worst_m, _relative(M, M_mj))
        worst_b = max(worst_b, _relative(bias, data.qfrc_bias))
    return worst_m, worst_b


def _relative(ours: np.ndarray, theirs: np.ndarray) -> float:
    scale = np.abs(theirs).max()
    gap = np.abs(ours - theirs).max()
    return float(gap / scale) if scale > 0 else float(gap)  # gravity off and at rest: the absolute gap


def main(argv: list[str] | None = None) -> int:
    from nsmc.errors import NsmcError
    from nsmc.robots.robot import load_robot

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args(argv)
    for path in args.files:
        try:
            robot = load_robot(path)
        except NsmcError as exc:
            print(f"refused  {path}: {str(exc).replace(str(path.resolve()), '').lstrip(': ')[:200]}")
            continue
        try:
            gap_m, gap_b = dynamics_gap(robot, path)
            gaps = f"M {gap_m:.1e}, bias {gap_b:.1e}"
        except Exception as exc:  # noqa: BLE001 - MuJoCo refusing a file is a finding, not a crash
            gaps = f"MuJoCo: {' '.join(str(exc).split())[:120]}"
        print(f"loaded   {path}: n = {robot.n}, {len(robot.computed_masses)} bodies' mass from meshes; {gaps}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
