"""The robot table of docs/robots.md: every arm through `nsmc run --robot`, gains from the model.

Runs each robot's default experiment in a subprocess (as a user would), reads the results
folder and prints a Markdown table: n, nq, the command, per law the status, the worst joint's
RMS Δq and the max Cartesian error over the last 70 %, and the real-time factor; whether the
NSMC meets the floors (RMS ≤ 1.5e-3 rad per joint, max Cartesian ≤ 2 mm). Takes minutes.

    python tools/robot_table.py [--out DIR] [ROBOT ...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

#: (robot argument, extra CLI arguments, developed on it (True) or held out). The two double
#: pendulums and the Bravo7 count as developed on: the K_i bound was measured on the pendulums,
#: the ripple share chosen on the continuous one, and the coupling limit written with the
#: Bravo7's wrist in view (its constant comes from planar2, the UR5 and the Panda alone).
ARMS = [
    ("planar2", [], True),
    ("ur5", [], True),
    ("panda", [], True),
    ("ur3", [], False),
    ("ur10", [], False),
    ("kinova", [], False),
    ("planar2_vertical", [], False),
    ("double_pendulum", [], True),
    ("double_pendulum_continuous", [], True),
    ("xarm7", [], False),
    ("z1", [], False),
    ("bravo7", [], True),
    ("asr_twodof", [], False),
    ("tiago", ["--chain", "torso_lift_link..arm_7_link"], False),
    ("talos", ["--chain", "torso_2_link..arm_left_7_link"], False),
    ("baxter", ["--chain", "torso..left_wrist"], False),
    ("tests/data/chain_continuous_prismatic.urdf", [], False),  # outside example-robot-data: 3 joints, one prismatic
    # example-robot-data's other manipulators, by file ("erd:" = below its robots/ folder), with their
    # defaults (end effector by name, grippers' massless or mimic joints locked by the loader);
    # added with issue 25 (the arms of every manipulator file), none tuned on
    ("erd:ur_description/urdf/ur5_gripper.urdf", [], False),
    ("erd:ur_description/urdf/ur10_joint_limited_robot.urdf", [], False),
    ("erd:panda_description/urdf/panda_collision.urdf", [], False),
    ("erd:bravo7_description/urdf/bravo7_gripper.urdf", [], False),
    ("erd:bluevolta_description/urdf/bluevolta_bravo7_no_ee.urdf", [], False),
    ("erd:falcon_description/urdf/falcon_bravo7_no_ee.urdf", [], False),
    ("erd:finger_edu_description/robots/finger_edu.urdf", [], False),
    ("erd:pr2_description/urdf/pr2.urdf", ["--chain", "torso_lift_link..l_gripper_tool_frame"], False),
    ("erd:romeo_description/urdf/romeo_small.urdf", ["--chain", "torso..l_wrist"], False),
    # dev: the circle's 10 %-of-reach fallback was made for this arm (its 5 cm circle never fits)
    ("erd:icub_description/robots/icub_reduced.urdf", ["--chain", "chest..l_hand"], True),
    ("erd:anymal_b_simple_description/robots/anymal-kinova.urdf", ["--chain", "base..j2s6s200_end_effector"], False),
    ("erd:borinot_description/urdf/borinot_flying_arm_2.urdf", [], False),
    ("erd:alex_description/urdf/alex_nub_hands.urdf", ["--chain", "Torso..leftNub"], False),
    ("erd:simple_humanoid_description/urdf/simple_humanoid.urdf", ["--chain", "torso..l_wrist"], False),
    ("erd:human_description/robots/human.urdf", ["--chain", "middle_thorax..left_hand"], False),
]


def robot_argument(robot: str) -> str:
    """The --robot argument: ``erd:PATH`` is PATH below example-robot-data's robots/ folder."""
    if not robot.startswith("erd:"):
        return robot
    from nsmc.robots.robot import example_robot_data_share

    share = example_robot_data_share()
    if share is None:
        raise SystemExit("example-robot-data is not installed")
    return str(share / "example-robot-data" / "robots" / robot.removeprefix("erd:"))


FLOORS = (1.5e-3, 2e-3)


def losses(robot: str, extra: list[str]) -> str:
    """The largest dry friction [N m] and viscous damping [N m s/rad] the kept joints' URDF declares
    (the floors are for arms without dry friction)."""
    from nsmc.robots.robot import load_robot

    chain = extra[extra.index("--chain") + 1] if "--chain" in extra else None
    arm = load_robot(robot_argument(robot), chain=chain)
    return f"{arm.friction.max():g} / {arm.damping.max():g}"


def run(robot: str, extra: list[str], out: Path) -> tuple[dict, float, str]:
    folder = out / robot.replace("/", "_").replace(":", "_")
    cmd = [
        sys.executable,
        "-m",
        "nsmc.cli",
        "run",
        "--robot",
        robot_argument(robot),
        *extra,
        "--no-plots",
        "--no-html",
        "--quiet",
        "--overwrite",
    ]
    start = time.perf_counter()
    done = subprocess.run([*cmd, "--out", str(folder)], capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        return {}, wall, done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}"
    runs = {}
    for label in ("NSMC", "CT"):
        meta = json.loads((folder / label / "meta.json").read_text())
        metrics = json.loads((folder / label / "metrics.json").read_text())
        runs[label] = (meta, metrics)
    return runs, wall, ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*", help="default: every arm of the table")
    parser.add_argument("--out", default="results/robot_table")
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from nsmc.results.status import run_status

    arms = [a for a in ARMS if not args.robots or a[0] in args.robots]
    head = "| robot | n | nq | command | set | NSMC status | NSMC RMS Δq [rad] | NSMC max cart [mm] | NSMC RTF | CT status | CT RMS Δq [rad] | CT max cart [mm] | floors (NSMC) | URDF friction / damping (max) | wall [s] |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for robot, extra, developed in arms:
        runs, wall, error = run(robot, extra, Path(args.out))
        command = f"`nsmc run --robot {robot}{' ' + ' '.join(extra) if extra else ''}`"
        if error:
            print(
                f"| {robot} | | | {command} | {'dev' if developed else 'held out'} | failed: {error} | | | | | | | | | {wall:.0f} |",
                flush=True,
            )
            continue
        cells = []
        for label in ("NSMC", "CT"):
            meta, m = runs[label]
            cells.append((run_status(m), max(m["rms_joint_error"]), m["max_cartesian_error"] * 1e3, m["real_time_factor"]))
        meta = runs["NSMC"][0]
        (s1, r1, c1, f1), (s2, r2, c2, _) = cells
        met = "met" if s1 == "ok" and r1 <= FLOORS[0] and c1 <= FLOORS[1] * 1e3 else "missed"
        print(
            f"| {robot} | {meta['robot']['n']} | {meta['robot']['nq']} | {command} | {'dev' if developed else 'held out'} | "
            f"{s1} | {r1:.2e} | {c1:.3f} | {f1:.1f} | {s2} | {r2:.2e} | {c2:.3f} | {met} | {losses(robot, extra)} | {wall:.0f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
