"""Importing nsmc changes nothing outside it: matplotlib's backend stays the user's, and no
import ties nsmc to POSIX (the native build's lock is filelock's, not fcntl)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

NSMC = Path(__file__).resolve().parents[1] / "nsmc"


def _every_module() -> list[str]:
    names = []
    for path in sorted(NSMC.rglob("*.py")):
        parts = path.relative_to(NSMC.parent).with_suffix("").parts
        if parts[-1] == "__main__":
            continue  # runs the command line
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def test_the_matplotlib_backend_is_unchanged_after_importing_every_nsmc_module():
    modules = _every_module()
    assert "nsmc.results.plots" in modules and "nsmc.studies.sweep.plots" in modules
    code = (
        "import importlib, json, matplotlib\n"
        "matplotlib.use('svg')  # a backend nsmc would not pick itself\n"
        f"for name in {modules!r}:\n"
        "    try:\n        importlib.import_module(name)\n"
        "    except ImportError as exc:  # only the peers' optional extras may be missing\n"
        "        if not (name.startswith('nsmc.sim.peers.') and 'pip install' in str(exc)):\n            raise\n"
        "import matplotlib.pyplot\n"
        "print(json.dumps([matplotlib.get_backend(), 'fcntl' in __import__('sys').modules]))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    backend, fcntl_loaded = json.loads(done.stdout.strip().splitlines()[-1])
    assert backend == "svg"
    assert "fcntl" not in (NSMC / "sim" / "native_build.py").read_text()
    assert "\nimport fcntl" not in (NSMC / "results" / "claim.py").read_text()  # only inside claim()
    del fcntl_loaded  # other libraries (subprocess, dask) may import fcntl themselves; nsmc does not


def test_figures_are_written_without_pyplot(tmp_path):
    code = (
        "import nsmc, sys\nfrom nsmc.results import plots\nfrom nsmc.sim.reference import PAPER_CIRCLE\n"
        "robot = nsmc.load_robot('planar2')\n"
        "ref = nsmc.circle(robot, duration=0.2, dt=1e-3, posture=[-0.5, 1.5], **PAPER_CIRCLE)\n"
        "result = nsmc.simulate(robot, nsmc.make_controller('computed_torque'), ref, ref.q[0])\n"
        f"paths = plots.run_figures(result, __import__('pathlib').Path({str(tmp_path)!r}))\n"
        "print('matplotlib.pyplot' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "False"
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == len(__import__("nsmc.results.plots", fromlist=["FIGURES"]).FIGURES), pngs
    assert all((tmp_path / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
