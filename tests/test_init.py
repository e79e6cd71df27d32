"""The top-level ``nsmc`` namespace: lazy (``nsmc --help`` loads neither numpy nor Pinocchio),
one version, ``python -m nsmc``, every exported name resolves."""

from __future__ import annotations

import importlib.metadata
import json
import subprocess
import sys

import pytest

import nsmc

HEAVY = ("numpy", "pinocchio", "matplotlib", "yourdfpy", "pandas", "dask", "meshcat")


def _modules_after(code: str) -> set[str]:
    """The top-level modules a fresh interpreter has imported after running ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def test_nsmc_help_imports_neither_numpy_nor_pinocchio():
    code = "import contextlib, io\nfrom nsmc.cli import main\nwith contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n    main(['--help'])"
    loaded = _modules_after(code)
    assert "nsmc" in loaded
    assert loaded.isdisjoint(HEAVY), sorted(loaded & set(HEAVY))


def test_import_nsmc_is_light_until_a_name_is_used():
    assert _modules_after("import nsmc").isdisjoint(HEAVY)
    assert {"numpy", "pinocchio"} <= _modules_after("import nsmc\nnsmc.load_robot")


def test_a_run_without_figures_imports_neither_matplotlib_nor_yourdfpy(tmp_path):
    code = (
        "import sys\nfrom nsmc.cli import main\n"
        f"main(['run', '--no-plots', '--no-html', '--quiet', '--out', {str(tmp_path / 'out')!r}])"
    )
    loaded = _modules_after(code)
    assert (tmp_path / "out" / "metrics.csv").is_file()
    assert {"numpy", "pinocchio"} <= loaded
    assert loaded.isdisjoint({"matplotlib", "yourdfpy", "pandas", "dask", "meshcat"}), loaded


def test_one_version_for_the_package_and_its_metadata():
    assert nsmc.__version__ == importlib.metadata.version("nsmc")
    done = subprocess.run([sys.executable, "-m", "nsmc", "--version"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == f"nsmc {nsmc.__version__}", done


def test_python_dash_m_nsmc_is_the_command():
    done = subprocess.run([sys.executable, "-m", "nsmc", "robots"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[1].startswith("planar2 ")


@pytest.mark.parametrize("name", [n for n in nsmc.__all__ if n != "__version__"])
def test_every_exported_name_resolves(name):
    assert getattr(nsmc, name) is not None
    assert name in dir(nsmc)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'load_robt'"):
        nsmc.load_robt  # noqa: B018
