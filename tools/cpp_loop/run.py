"""Run the C++ prototype of the paper loop beside nsmc.simulate and print the comparison.

    bash tools/cpp_loop/build.sh && .venv/bin/python tools/cpp_loop/run.py [--reps 5]

Same robot, reference, gains and start as experiments/paper_theorem1.toml; prints µs per
step of both loops, the aba floor each measures in its own process, and how far the C++
trajectory is from nsmc's (it is a re-implementation, so rounding differs).
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import nsmc
from nsmc.studies.bench import floor_us, make_setup

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--robot", default="planar2", choices=["planar2", "ur5"])  # lossless URDFs only
    args = parser.parse_args()
    lib = ctypes.CDLL(str(HERE / "libnsmc_loop.so"))
    setup = make_setup(args.robot, None)
    robot, ref = setup.robot, setup.reference
    model_file = Path(tempfile.mkdtemp(prefix="nsmc_cpp_")) / "model.bin"
    robot.model.saveToBinary(str(model_file))  # the very model nsmc simulates (joints locked)
    name, params = setup.laws["nsmc"]
    law = nsmc.make_controller(name, **params)
    steps, n = ref.t.size - 1, robot.n
    gains = law.resolve_gains(law.params, n)
    dbl = ctypes.POINTER(ctypes.c_double)

    def ptr(a: np.ndarray):
        return np.ascontiguousarray(a, dtype=float).ctypes.data_as(dbl)

    arrays = [
        np.ascontiguousarray(a, dtype=float)
        for a in (ref.q, ref.v, ref.a, setup.q0, setup.v0, gains["kd"], gains["alpha"], gains["ki"])
    ]
    gamma = float(np.asarray(law.params.gamma).ravel()[0])
    k, lam = float(gains["k"][0]), float(gains["lam"][0])
    cpp, cpp_floor, py, py_floor = [], [], [], []
    for _ in range(args.reps):
        out_q, out_tau, seconds = np.zeros((steps + 1, robot.nq)), np.zeros((steps + 1, n)), np.zeros(2)
        lib.nsmc_loop(
            str(model_file).encode(), steps, ctypes.c_double(ref.dt), 1, *map(ptr, arrays[:8]),
            ctypes.c_double(k), ctypes.c_double(lam), ctypes.c_double(gamma), ptr(out_q), ptr(out_tau), ptr(seconds),
        )  # fmt: skip
        cpp.append(seconds[0] / steps * 1e6)
        cpp_floor.append(seconds[1] / steps * 1e6)
        tic = time.perf_counter()
        result = nsmc.simulate(robot, nsmc.make_controller(name, **params), ref, setup.q0, setup.v0)
        py.append((time.perf_counter() - tic) / steps * 1e6)
        py_floor.append(floor_us(setup, result, "rk4", 1, None))
    med = statistics.median
    print(f"{args.robot}, NSMC, RK4, {steps} steps, medians of {args.reps}:")
    print(
        f"  C++ loop     {med(cpp):7.2f} µs/step, floor (aba in C++) {med(cpp_floor):.2f}, (total - floor)/floor {med(cpp) / med(cpp_floor) - 1:.2f}"
    )
    print(
        f"  Python loop  {med(py):7.2f} µs/step, floor (aba from Python) {med(py_floor):.2f}, (total - floor)/floor {med(py) / med(py_floor) - 1:.2f}"
    )
    print(
        f"  Python loop over the C++ loop: {med(py) / med(cpp):.1f}x; real-time factors {1e3 / med(cpp):.0f} and {1e3 / med(py):.0f}"
    )
    print(
        f"  max |q_cpp - q_nsmc| = {np.abs(out_q - result.q).max():.2e} rad, max |tau_cpp - tau_nsmc| = {np.abs(out_tau - result.tau).max():.2e} N m"
    )


if __name__ == "__main__":
    main()
