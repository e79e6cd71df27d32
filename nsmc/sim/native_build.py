"""Build nsmc's C++ plant step (``nsmc/sim/native/plant_step.cpp``) and closed loop
(``closed_loop.cpp``; both use ``stepper.hpp``) once per machine, and load them: the two
translation units compile side by side (a core each) and link into one extension module.

The extension is compiled against the Pinocchio that nsmc runs with (the pin wheel's headers
and its ``libpinocchio_default``, Eigen's headers from ``cmeel-eigen``) and kept in a cache
folder, one build per source, Pinocchio, numpy and Python version. A build takes about a minute,
so it is explicit: ``nsmc build`` (or :func:`build`), which the ``nsmc`` command also runs on
first use with a message. A library call never compiles: :func:`plant_module` loads a build
that exists, and until one does the simulator uses the Python step (same results bit for bit,
tests/test_native_plant.py, only slower) and says so once. Concurrent builds (a sweep's
workers, pytest) wait for one compile under a file lock (``filelock``: any platform).

``NSMC_NATIVE=0`` turns the native step off. When it cannot be built (no C++ compiler, no
Python headers), :func:`prepare` says why in one line and nsmc falls back to the Python step.

Environment: ``NSMC_NATIVE`` (``0`` off, anything else on), ``NSMC_CACHE_DIR`` (see
``nsmc.results.cache``), ``CXX`` (default ``c++``).
"""

from __future__ import annotations

import functools
import importlib.machinery
import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path
from types import ModuleType

import numpy as np

from nsmc.results import cache

SOURCE = Path(__file__).resolve().parent / "native" / "plant_step.cpp"
#: The translation units, compiled side by side, then linked into the module
UNITS = (SOURCE, SOURCE.parent / "closed_loop.cpp")
#: Every file the build reads: the units and the header they share
SOURCES = (*UNITS, SOURCE.parent / "stepper.hpp")
MODULE = "_nsmc_plant"
# What pinocchio's CMake target asks of its users, plus the explicit-instantiation switch so
# aba and integrate are the wheel's own compiled code (extern templates), not a re-compile.
DEFINES = (
    "NDEBUG",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)
# No -march: Eigen's objects must have the alignment the wheel was built with, and without
# FMA instructions every product and sum is rounded once, as numpy does.
FLAGS = ("-O2", "-std=c++17", "-fPIC", "-w")


class NativeUnavailable(Exception):
    """Why the native step cannot be built here (one line)."""


def enabled() -> bool:
    return os.environ.get("NSMC_NATIVE", "1") != "0"


@functools.cache
def plant_module() -> ModuleType | None:
    """The compiled module if a build exists, else None (said once); never compiles."""
    if not enabled():
        return None
    try:
        path = _target()
    except NativeUnavailable as reason:
        _unavailable(reason)
        return None
    if not path.exists():
        print(
            "nsmc: the native plant step is not built yet; using the Python step (same results, slower); "
            "`nsmc build` compiles it (once, about a minute)",
            file=sys.stderr,
        )
        return None
    try:
        return _load(path)
    except NativeUnavailable as reason:
        _unavailable(f"{reason}; `nsmc build --force` rebuilds it")
        return None


def prepare() -> ModuleType | None:
    """The compiled module, built now (with a message) if need be: what the ``nsmc`` command
    runs before it simulates. None when off, or not buildable here (the reason said once)."""
    if not enabled():
        return None
    try:
        path = build()
        try:
            _load(path)
        except NativeUnavailable:  # a damaged file in the cache (disk error, a hand copy): build anew, once
            seen = path.stat()
            build(replacing=(seen.st_ino, seen.st_mtime_ns))
    except NativeUnavailable as reason:
        _unavailable(reason)
        return None
    return plant_module()


def _unavailable(reason: object) -> None:
    print(f"nsmc: native plant step unavailable ({reason}); using the Python step (same results, slower)", file=sys.stderr)


def built() -> Path | None:
    """The build for this Pinocchio, numpy and Python, if it exists."""
    try:
        path = _target()
    except NativeUnavailable:
        return None
    return path if path.exists() else None


def _prefix() -> Path:
    """The cmeel prefix of the installed pin wheel (include/, lib/)."""
    try:
        prefix = Path(str(importlib.metadata.distribution("pin").locate_file("cmeel.prefix")))
    except importlib.metadata.PackageNotFoundError as error:
        raise NativeUnavailable("the pin wheel is not installed") from error
    return prefix


def _commands(output: Path) -> tuple[list[list[str]], list[str]]:
    """The compile command of each translation unit (an object file beside ``output``) and the
    link command that makes ``output`` of them."""
    compiler = shutil.which(os.environ.get("CXX", "c++"))
    if compiler is None:
        raise NativeUnavailable(f"no C++ compiler '{os.environ.get('CXX', 'c++')}' on PATH")
    prefix = _prefix()
    python_include = Path(sysconfig.get_paths()["include"])
    needed = {
        "Python headers (Python.h)": python_include / "Python.h",
        "Pinocchio headers": prefix / "include" / "pinocchio" / "algorithm" / "aba.hpp",
        "Eigen headers (pip install cmeel-eigen)": prefix / "include" / "eigen3" / "Eigen" / "Core",
        "libpinocchio_default": prefix / "lib" / "libpinocchio_default.so",
    }
    for what, path in needed.items():
        if not path.exists():
            raise NativeUnavailable(f"{what} not found at {path}")
    lib = prefix / "lib"
    include = [
        f"-I{python_include}",
        f"-I{np.get_include()}",
        f"-I{prefix / 'include'}",
        f"-I{prefix / 'include' / 'eigen3'}",
    ]
    objects = [output.parent / f"{unit.stem}.o" for unit in UNITS]
    compiles = [
        [compiler, *FLAGS, *(f"-D{define}" for define in DEFINES), *include, "-c", str(unit), "-o", str(obj)]
        for unit, obj in zip(UNITS, objects)
    ]
    link = [
        compiler,
        "-shared",
        "-fPIC",
        *map(str, objects),
        "-o",
        str(output),
        f"-L{lib}",
        f"-Wl,-rpath,{lib}",
        "-lpinocchio_default",
        "-lboost_serialization",
    ]
    return compiles, link


def _compile(compiles: list[list[str]], link: list[str]) -> None:
    """Run the compiles at once (one process each), then the link; NativeUnavailable with the
    compiler's first error line if one fails."""
    running = [subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for command in compiles]
    failures = []
    for process in running:
        _, err = process.communicate()
        if process.returncode != 0:
            failures.append((process.returncode, err))
    if not failures:
        done = subprocess.run(link, capture_output=True, text=True)
        if done.returncode != 0:
            failures.append((done.returncode, done.stderr))
    if failures:
        code, err = failures[0]
        first = next((line for line in err.splitlines() if "error" in line), "no message")
        raise NativeUnavailable(f"the compiler failed (exit {code}): {first.strip()[:300]}")


def _key() -> str:
    """Everything the binary depends on: a change to any gives a new build."""
    import pinocchio as pin

    parts = [
        *(path.read_bytes() for path in SOURCES),
        pin.__version__,
        np.__version__,
        sys.version,
        str(_prefix()),
        " ".join(FLAGS + DEFINES),
    ]
    return cache.key(parts, 16)


def _target() -> Path:
    """Where the build for this source, Pinocchio, numpy and Python lives (it may not exist)."""
    return cache.cache_dir() / f"native-{_key()}" / f"{MODULE}{sysconfig.get_config_var('EXT_SUFFIX')}"


def build(force: bool = False, replacing: tuple[int, int] | None = None) -> Path:
    """The built extension's path: compiled now unless a build with the same key exists
    (``force``: compiled again, replacing it; ``replacing``: the (inode, mtime) of a damaged
    file, compiled again unless another process has replaced that file meanwhile). Raises
    NativeUnavailable with the reason."""
    from filelock import FileLock

    target = _target()
    folder = target.parent

    def usable() -> bool:
        if force or not target.exists():
            return False
        seen = target.stat()
        return replacing is None or (seen.st_ino, seen.st_mtime_ns) != replacing

    if usable():
        return target
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise NativeUnavailable(f"cannot create the cache folder {folder}: {error.strerror}") from error
    with FileLock(folder / "build.lock"):
        if usable():  # another process built it while this one waited
            return target
        with tempfile.TemporaryDirectory(dir=folder) as scratch:
            partial = Path(scratch) / target.name
            compiles, link = _commands(partial)
            print(f"nsmc: compiling the native plant step into {folder} (once, about a minute)", file=sys.stderr)
            tic = time.perf_counter()
            _compile(compiles, link)
            os.replace(partial, target)  # atomic: a reader sees no file or the whole one
            print(f"nsmc: native plant step built in {time.perf_counter() - tic:.0f} s", file=sys.stderr)
    plant_module.cache_clear()  # a process that found no build before finds this one now
    return target


@functools.cache  # one module object per file, however many callers ask (a failed load is not kept)
def _load(path: Path) -> ModuleType:
    loader = importlib.machinery.ExtensionFileLoader(MODULE, str(path))
    spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
    if spec is None:
        raise NativeUnavailable(f"cannot load {path}: not an extension module")
    try:
        module = importlib.util.module_from_spec(spec)  # dlopen happens here
        loader.exec_module(module)
    except ImportError as error:
        raise NativeUnavailable(f"cannot load {path}: {error}") from error
    return module
