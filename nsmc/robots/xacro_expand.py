"""xacro files expanded with the PyPI ``xacro`` and no ROS install, in a Python process of
nsmc's own held to a CPU-time and a memory limit (xacro evaluates the file's ``${...}``
expressions, which may loop or allocate without end: ``expand_xacro``; the work itself is
``expand_here``).

xacro resolves ``$(find PKG)`` through ``ament_index_python`` (not on PyPI), reads the
environment for ``$(env)``/``$(optenv)``, and opens every include and ``load_yaml`` file it is
told to. Expansion here replaces those hooks while it runs:

- ``$(find PKG)`` is the package's folder among the declared package folders
  (:mod:`nsmc.robots.packages`); declared nowhere, the file's own folder or its parent where the
  path after it (``$(find PKG)/urdf/arm.xacro``) is there, with a warning; else a refusal that
  says how to declare it;
- ``$(optenv NAME default)`` is its default, ``$(env NAME)`` a refusal unless the user allows
  that variable (``--xacro-env NAME``): a robot file does not get to read the environment;
- every file xacro opens (includes, ``load_yaml``) is checked against the rule of which files a
  robot file may read (resolved, symlinks included, before the check).

xacro keeps its state in module globals (file stack, substitution context, root folder), so
expansions are serialised by one lock. What xacro refuses is a BadRobotFile naming the file.
"""

from __future__ import annotations

import builtins
import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import threading
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from nsmc.errors import BadRobotFile
from nsmc.robots.mesh_policy import broad_folders, inside, shown
from nsmc.robots.packages import PackageDirs, beside_the_file, beside_warnings, nearby_root

_LOCK = threading.Lock()  # xacro's module-global state: one expansion at a time


@dataclass(frozen=True)
class Expansion:
    """A xacro file's URDF text and what xacro printed as warnings."""

    text: str
    warnings: tuple[str, ...]


class _Refused(Exception):
    """A hook's refusal, carried out of xacro unchanged (its own exceptions get rewrapped)."""


def parse_xacro_args(items: Iterable[str] | Mapping[str, str], where: str = "--xacro-arg") -> dict[str, str]:
    """``NAME:=VALUE`` strings (or a mapping) as xacro's mappings; refuse any other spelling."""
    if isinstance(items, Mapping):
        return {str(k): str(v) for k, v in items.items()}
    out = {}
    for item in items:
        name, sep, value = str(item).partition(":=")
        if not sep or not name.strip():
            raise BadRobotFile(f"{where} {item!r}: expected NAME:=VALUE")
        out[name.strip()] = value
    return out


#: what one expansion may take, in a process of its own: xacro evaluates the file's Python
#: expressions (``${...}``), which may loop or allocate without end
XACRO_CPU_SECONDS = 5  # a large robot expands in a second or two (CPU time: the same on a loaded machine)
XACRO_MEMORY_BYTES = 2 * 2**30


def expand_xacro(
    path: Path,
    *,
    args: Mapping[str, str] | None = None,
    env: Iterable[str] = (),
    packages: PackageDirs,
    read_roots: Sequence[Path],
) -> Expansion:
    """Expand the xacro file ``path`` to URDF text, in a child process held to XACRO_CPU_SECONDS
    of CPU and XACRO_MEMORY_BYTES of memory (``expand_here`` does the work there).

    Raises:
        BadRobotFile: as ``expand_here``; or the expansion ran out of its time or memory.
    """
    path = Path(path).resolve()
    request = {
        "path": str(path),
        "args": dict(args or {}),
        "env": list(env),
        "roots": [str(r) for r in packages.roots],
        "named": {name: str(folder) for name, folder in packages.named.items()},
        "read_roots": [str(r) for r in read_roots],
    }
    # -P: the working folder is not put first on sys.path (a json.py or yaml.py there would run as
    # code); the folder this nsmc is imported from comes last, so that the child finds the same nsmc
    here = str(Path(__file__).resolve().parents[2])
    start = f"import sys; sys.path.append({here!r}); from nsmc.robots.xacro_expand import _child; _child()"
    try:
        done = subprocess.run(
            [sys.executable, "-P", "-c", start],
            input=json.dumps(request),
            capture_output=True,
            text=True,
            timeout=4 * XACRO_CPU_SECONDS,  # wall time: a loaded machine gives the child less than a core
        )
    except subprocess.TimeoutExpired:
        raise BadRobotFile(f"{path}: xacro: the expansion did not end in {4 * XACRO_CPU_SECONDS} s; refused") from None
    try:
        reply = json.loads(done.stdout.splitlines()[-1])
    except (IndexError, ValueError):
        if done.returncode in (-signal.SIGXCPU, -signal.SIGKILL):
            raise BadRobotFile(
                f"{path}: xacro: the expansion took more than {XACRO_CPU_SECONDS} s of CPU (an expression that does not end?)"
            ) from None
        said = " ".join(done.stderr.split())[-300:] or f"exit status {done.returncode}"
        raise BadRobotFile(f"{path}: xacro: the expansion failed ({said})") from None
    if "refused" in reply:
        raise BadRobotFile(reply["refused"])
    return Expansion(reply["text"], tuple(reply["warnings"]))


def _child() -> None:
    """The child process of ``expand_xacro``: one expansion, the request on stdin (JSON), the
    reply as the last line of stdout, under the limits set here first."""
    import resource

    resource.setrlimit(resource.RLIMIT_CPU, (XACRO_CPU_SECONDS, XACRO_CPU_SECONDS + 5))
    resource.setrlimit(resource.RLIMIT_AS, (XACRO_MEMORY_BYTES, XACRO_MEMORY_BYTES))
    request = json.loads(sys.stdin.read())
    path = Path(request["path"])
    try:
        expansion = expand_here(
            path,
            args=request["args"],
            env=request["env"],
            packages=PackageDirs([Path(r) for r in request["roots"]], {k: Path(v) for k, v in request["named"].items()}),
            read_roots=[Path(r) for r in request["read_roots"]],
        )
        reply = {"text": expansion.text, "warnings": list(expansion.warnings)}
    except BadRobotFile as exc:
        reply = {"refused": str(exc)}
    except MemoryError:
        reply = {"refused": f"{path}: xacro: the expansion needs more than {XACRO_MEMORY_BYTES / 2**30:g} GiB of memory; refused"}
    print(json.dumps(reply))


def expand_here(
    path: Path,
    *,
    args: Mapping[str, str] | None = None,
    env: Iterable[str] = (),
    packages: PackageDirs,
    read_roots: Sequence[Path],
) -> Expansion:
    """Expand the xacro file ``path`` to URDF text in this process.

    Args:
        args: xacro arguments (``NAME:=VALUE`` on xacro's command line).
        env: environment variables ``$(env NAME)`` may read.
        packages: what ``$(find PKG)`` resolves against.
        read_roots: resolved folders whose trees xacro may open files in.

    Raises:
        BadRobotFile: what xacro refuses, an unknown package, a file outside the folders a robot
            file may read, an environment variable not allowed; one line naming ``path``.
    """
    import xacro  # imported here: only xacro files pay for it
    import xacro.color
    import xacro.substitution_args as substitution

    path = Path(path).resolve()
    allowed_env = frozenset(env)

    beside: dict[str, Path] = {}
    texts: list[str] = []  # the attribute texts xacro is evaluating, outermost first
    eval_text = xacro.eval_text

    def evaluating(text, symbols):
        """xacro's ``eval_text``, noting the text: ``$(find PKG)`` is resolved alone, without the
        path that follows it, which the fallback beside the file needs."""
        texts.append(text if isinstance(text, str) else "")
        try:
            return eval_text(text, symbols)
        finally:
            texts.pop()

    def below(package: str) -> str:
        """The path the text being evaluated asks below ``$(find package)``, up to a space or a
        ``$`` (a substitution not yet made): ``$(find pkg)/urdf/${name}.xacro`` asks ``urdf/``."""
        for text in reversed(texts):
            _, found, after = text.partition(f"$(find {package})")
            if found:
                return re.split(r"[\s$]", after, maxsplit=1)[0]
        return ""

    def find(package: str) -> str:
        folder = packages.find(package)
        if folder is None:  # declared nowhere: the folder beside the file that holds what it asks, if one does
            folder = beside.get(package) or beside_the_file(path, below(package), broad_folders())
            if folder is not None:
                beside.setdefault(package, folder)
        if folder is None:
            nearby = nearby_root(path, package, broad_folders())
            retry = (
                f"; a folder {package!r} is at {shown(str(nearby[1]))}: --package-dir {shown(str(nearby[0]))}"
                if nearby
                else f" (--package-dir ROOT or --package-dir {package}=PATH)"
            )
            raise _Refused(f"$(find {package}): no package {package!r} among the declared package folders{retry}")
        return str(folder)

    def env_value(name: str) -> str:
        if name not in allowed_env:
            raise _Refused(f"$(env {name}): a robot file does not read the environment unless allowed (--xacro-env {name})")
        if name not in os.environ:
            raise _Refused(f"$(env {name}): the variable is not set")
        return os.environ[name]

    def optenv_value(name: str, default: str = "") -> str:
        return os.environ[name] if name in allowed_env and name in os.environ else default

    unprefixed: list[Path] = []  # files written with ROS 1's xacro tags without the prefix

    def guarded_open(file, *rest, **kwargs):
        target = Path(os.fspath(file)).resolve()
        if not inside(target, read_roots):
            raise _Refused(f"reads {shown(str(target))}, outside the folders a robot file may read (--package-dir)")
        stream = builtins.open(target, *rest, **kwargs)
        if rest or kwargs:  # not xacro's own read of an XML file
            return stream
        with stream:
            text = stream.read()
        prefixed, count = with_xacro_prefix(text)
        if count:
            unprefixed.append(target)
        return io.StringIO(prefixed)

    replaced = [
        (substitution, "_eval_find", find),
        (xacro, "eval_text", evaluating),
        (substitution, "_eval_env", env_value),
        (substitution, "_eval_optenv", optenv_value),
        (xacro, "root_dir", os.curdir),
        (xacro, "open", guarded_open),  # parse() and load_yaml() look ``open`` up in the module first
    ]
    evaluated = substitution._eval_dict  # $(eval ...)'s namespace holds the functions themselves
    printed = io.StringIO()
    # xacro prints its warnings to sys.stderr: give its modules a sys of their own whose stderr
    # is a buffer (the process's stderr stays the process's: another thread's output is not caught)
    quiet = _SysWithStderr(printed)
    replaced += [(xacro, "sys", quiet), (xacro.color, "sys", quiet)]
    with _LOCK, _patched(replaced), _patched_items(evaluated, {"find": find, "env": env_value, "optenv": optenv_value}):
        try:
            doc = xacro.process_file(str(path), mappings=dict(args or {}), verbosity=1)
            text = doc.toprettyxml(indent="  ")
        except _Refused as exc:
            raise BadRobotFile(f"{path}: xacro: {exc}") from None
        except RecursionError:
            raise BadRobotFile(f"{path}: xacro: macros or includes nest too deep") from None
        except Exception as exc:  # noqa: BLE001 - xacro raises many kinds (XacroException, ExpatError, NameError, ...)
            refused = _refusal_in(exc)
            if refused is not None:
                raise BadRobotFile(f"{path}: xacro: {refused}") from None
            message = " ".join(str(exc).split()) or type(exc).__name__
            undefined = re.fullmatch(r"Undefined substitution argument (\S+)", message)
            if undefined:  # an argument the including file passes (hello-robot's stretch_main.xacro)
                name = undefined.group(1)
                folder = _folder_for_arg(path, name)
                value = shown(str(folder)) if folder else "VALUE"
                message += f": give it with --xacro-arg {name}:={value}, or load the file that includes this one"
            elif "No such file or directory" in message and (declared := _declared_args(path, args or {})):
                message = (
                    f"{message.split(' [Errno')[0][:200]} (the file's arguments: {declared}; --xacro-arg NAME:=VALUE sets one)"
                )
            raise BadRobotFile(f"{path}: xacro cannot expand it: {message[:500]}") from None
    warnings = tuple(f"{path}: xacro: {line.strip()}" for line in printed.getvalue().splitlines() if line.strip())
    warnings = (
        *(
            f"{path}: xacro: {shown(str(f))} writes ROS 1's xacro tags without the xacro: prefix (<property>, <macro>, ...):"
            " read as xacro's, as ROS 1's xacro did (the PyPI xacro no longer does)"
            for f in dict.fromkeys(unprefixed)
        ),
        *warnings,
    )
    return Expansion(text, (*beside_warnings(path, beside), *warnings))


#: ROS 1's xacro read these tags without the ``xacro:`` prefix (deprecated there, dropped since)
_UNPREFIXED = re.compile(r"<(/?)(property|macro|include|insert_block|arg|if|unless)(?=[\s/>])")


#: folders of the file's trees _folder_for_arg looks through, at most
_FOLDERS_SEARCHED = 2000


def _folder_for_arg(path: Path, name: str) -> Path | None:
    """Where the file writes ``$(arg NAME)/REST`` (hello-robot's tools: ``$(arg tool_mesh_dir)/x.STL``,
    a folder the including file passes), the folder of the file's own tree or its parent's (the
    folders it may read unasked) that holds every such REST, nearest the file first; None where
    the argument prefixes no path or no folder holds them all."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return None
    wanted = sorted(set(re.findall(r"\$\(arg " + re.escape(name) + r"\)/([^\s\"'<>$]+)", text)))
    if not wanted or any(".." in Path(rest).parts for rest in wanted):  # a folder's own files only
        return None
    own = path.resolve().parent
    roots = [folder for folder in (own, own.parent) if folder not in broad_folders()]
    searched = 0
    for root in roots:
        for folder, _, _ in os.walk(root):
            searched += 1
            if searched > _FOLDERS_SEARCHED:
                return None
            if all((Path(folder) / rest).is_file() for rest in wanted):
                return Path(folder)
    return None


def _declared_args(path: Path, given: Mapping[str, str], most: int = 4) -> str:
    """The top-level ``<xacro:arg>`` of the file the user did not give, as ``name='default'``
    (the first ``most``): an include built from them that is missing most often wants one set
    (hello-robot's SE4.xacro includes ``$(arg pkg_path)/SE4_$(arg batch)/...``, both "none")."""
    try:
        root = ET.fromstring(path.read_bytes())
    except (OSError, ET.ParseError):
        return ""
    found = [
        f"{element.get('name')}={element.get('default', '')!r}"
        for element in root
        if isinstance(element.tag, str) and element.tag.endswith("}arg") and element.get("name") not in given
    ]
    return ", ".join(found[:most]) + (f" and {len(found) - most} more" if len(found) > most else "")


def with_xacro_prefix(text: str) -> tuple[str, int]:
    """``text`` with ROS 1's unprefixed xacro tags (``<property>``, ``<macro>``, ``<include>``,
    ``<insert_block>``, ``<arg>``, ``<if>``, ``<unless>``) given the ``xacro:`` prefix, and how
    many there were; unchanged where the file does not declare the xacro namespace (none of these
    is a URDF element)."""
    if "xmlns:xacro" not in text:
        return text, 0
    return _UNPREFIXED.subn(r"<\1xacro:\2", text)


class _SysWithStderr:
    """The sys module, but with its own ``stderr``."""

    def __init__(self, stderr: io.StringIO) -> None:
        self.stderr = stderr

    def __getattr__(self, name: str):
        return getattr(sys, name)


def _refusal_in(exc: BaseException) -> _Refused | None:
    """A hook's refusal inside the exceptions xacro wrapped it in (``.exc``, causes, contexts)."""
    seen: set[int] = set()
    stack = [exc]
    while stack:
        current = stack.pop()
        if id(current) in seen:
            continue
        seen.add(id(current))
        if isinstance(current, _Refused):
            return current
        stack += [
            e for e in (getattr(current, "exc", None), current.__cause__, current.__context__) if isinstance(e, BaseException)
        ]
    return None


@contextlib.contextmanager
def _patched(replaced: Sequence[tuple[object, str, object]]) -> Iterator[None]:
    """Set module attributes for the duration, then restore (or remove) them."""
    missing = object()
    saved = [(module, name, getattr(module, name, missing)) for module, name, _ in replaced]
    for module, name, value in replaced:
        setattr(module, name, value)
    try:
        yield
    finally:
        for module, name, value in saved:
            if value is missing:
                delattr(module, name)
            else:
                setattr(module, name, value)


@contextlib.contextmanager
def _patched_items(table: dict, values: Mapping[str, object]) -> Iterator[None]:
    saved = {key: table[key] for key in values if key in table}
    table.update(values)
    try:
        yield
    finally:
        for key in values:
            table.pop(key, None)
        table.update(saved)


if __name__ == "__main__":
    _child()
