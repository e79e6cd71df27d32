"""The NSMC against computed torque on the paper's arm, from the Python API.

Both laws track the paper's circle while the arm carries a 1 kg payload that neither is told
about (computed torque uses the payload-free model of the URDF). The script prints each run's
metrics, saves the two runs, one figure overlaying their Cartesian errors, and a
``replay.html`` that plays both arms in a browser.

    python examples/compare_nsmc_ct.py [OUT] [--duration SECONDS]

OUT defaults to ``results/compare_nsmc_ct``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no window, runs headless
import matplotlib.pyplot as plt
import numpy as np

import nsmc
from nsmc.sim.reference import PAPER_CIRCLE
from nsmc.viewer.replay import write_replay
from nsmc.viewer.scene import tracks_for


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", type=Path, default=Path("results/compare_nsmc_ct"))
    parser.add_argument("--duration", type=float, default=5.0, help="simulated time [s] (default 5)")
    args = parser.parse_args()

    robot = nsmc.load_robot("planar2")
    ref = nsmc.circle(robot, duration=args.duration, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)
    scenario = nsmc.Scenario(payload=nsmc.Payload(mass=1.0))
    # matched gains (docs/robots.md, the gain rule): position pole 20 1/s, velocity poles [360, 690] 1/s
    laws = {
        "NSMC": nsmc.make_controller("neuro_sliding_mode", kd=[298.0, 29.82], alpha=20.0, ki=0.1, gamma=[10.0, 3.0]),
        "computed torque": nsmc.make_controller("computed_torque", kp=[7200.0, 13800.0], kv=[380.0, 710.0]),
    }

    results = []
    for label, law in laws.items():
        result = nsmc.simulate(robot, law, ref, q0=ref.q[0] + 0.3, scenario=scenario)
        result.meta["label"] = label
        metrics = nsmc.compute_metrics(result)
        rms = ", ".join(f"{e:.2e}" for e in metrics["rms_joint_error"])
        late = 1e3 * np.max(result.cartesian_error[result.t >= 1.0])
        print(f"{label:16s} rms joint error [{rms}] rad, max Cartesian error after 1 s {late:.3f} mm")
        result.save(args.out / label.replace(" ", "_"), metrics=metrics)
        results.append(result)

    fig, ax = plt.subplots(figsize=(7, 3.8))
    for r in results:
        ax.semilogy(r.t, np.maximum(r.cartesian_error, 1e-12) * 1e3, label=r.meta["label"])
    ax.set(xlabel="time t [s]", ylabel="Cartesian error [mm]", title="planar2, paper circle, 1 kg unknown payload")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.savefig(args.out / "cartesian_error.png", dpi=120, bbox_inches="tight")
    plt.close(fig)

    tracks = tracks_for([(r.meta["label"], r) for r in results], [robot] * len(results))
    replay, warnings = write_replay(args.out / "replay.html", tracks, "NSMC against computed torque")
    for w in warnings:
        print("warning:", w)
    print(f"wrote {args.out}/ (two runs, cartesian_error.png, {replay.name})")


if __name__ == "__main__":
    main()
