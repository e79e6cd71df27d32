"""A simulated FR3 (franka-sim) on 127.0.0.1:1337 for the driver's tests.

franka-sim pins numpy 1.26 and mujoco 3.2, which the project's venv cannot share, so it gets
a venv of its own, made once per machine under the user's cache folder (never in the
checkout; a file lock keeps two processes from building it at once). Its bundled FR3 URDF is
turned into an MJCF offline (no meshes, an armature on every joint: without one the server's
own idle hold makes joint 7 oscillate between its torque limits), and the server is started
with ``$FR3_MJCF`` pointing at it. Ready means a real client handshake: a
``pylibfranka.Robot`` connects and one ``read_once`` answers (the port opens before the model
is compiled). Stopped with SIGINT, then killed if it does not go.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from filelock import FileLock

#: the franka-sim release the tests run against
FRANKA_SIM_VERSION = "1.1.7"
#: armature of every joint of the simulated arm [kg m²] (see the module's docstring)
ARMATURE = 0.1
HOST = "127.0.0.1"
#: the only port libfranka connects to: tests that start a server run one at a time
PORT = 1337
#: how long a server may take to answer its first handshake [s]
READY_TIMEOUT = 60.0

#: run in the server's venv: the bundled URDF without visual/collision elements, through
#: MuJoCo's URDF import, saved as MJCF with an armature on every joint
_MJCF_SCRIPT = r"""
import re, sys, tempfile, xml.etree.ElementTree as ET
from pathlib import Path
import mujoco, franka_sim
urdf = Path(franka_sim.__file__).parent / "models" / "fr3.urdf"
text = re.sub(r"<(visual|collision)\b.*?</\1>", "", urdf.read_text(), flags=re.S)
out, armature = Path(sys.argv[1]), sys.argv[2]
with tempfile.TemporaryDirectory() as tmp:
    stripped = Path(tmp) / "fr3.urdf"
    stripped.write_text(text)
    raw = Path(tmp) / "fr3_raw.xml"
    mujoco.mj_saveLastXML(str(raw), mujoco.MjModel.from_xml_path(str(stripped)))
    tree = ET.parse(raw)
for joint in tree.iter("joint"):
    joint.set("armature", armature)
tree.write(out)
model = mujoco.MjModel.from_xml_path(str(out))
assert model.njnt == 7 and (model.dof_armature == float(armature)).all(), model.dof_armature
"""

#: run in the server's venv instead of ``-m franka_sim.run_server``: the same server, which from
#: the moment the file GARBAGE_FLAG exists publishes garbage states (every joint position
#: GARBAGE_Q), as a faulty robot or a corrupted stream would; its physics goes on untouched
_GARBAGE_SCRIPT = r"""
import os, runpy
from franka_sim.mujoco_franka_sim import MujocoFrankaSim
value, flag, garbage = float(os.environ["GARBAGE_Q"]), os.environ["GARBAGE_FLAG"], []
published = MujocoFrankaSim.get_robot_state
def get_robot_state(self):
    state = published(self)
    if not garbage and os.path.exists(flag):
        garbage.append(True)
    return {**state, "q": [value] * len(state["q"])} if garbage else state
MujocoFrankaSim.get_robot_state = get_robot_state
runpy.run_module("franka_sim.run_server", run_name="__main__")
"""


def cache_folder() -> Path:
    """The user's cache folder for nsmc ($XDG_CACHE_HOME/nsmc, else ~/.cache/nsmc)."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "nsmc"


def server_venv() -> Path:
    """The server's venv with franka-sim installed and the offline MJCF built (made once)."""
    venv = cache_folder() / f"franka-sim-{FRANKA_SIM_VERSION}"
    done = venv / "nsmc-ready"
    venv.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(venv) + ".lock"):
        if not done.exists():
            subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
            pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", f"franka-sim=={FRANKA_SIM_VERSION}"]
            subprocess.run(pip, check=True, stdout=subprocess.DEVNULL)
            subprocess.run([str(venv / "bin" / "python"), "-c", _MJCF_SCRIPT, str(mjcf_path(venv)), str(ARMATURE)], check=True)
            done.write_text(FRANKA_SIM_VERSION)
    return venv


def mjcf_path(venv: Path) -> Path:
    return venv / f"fr3_armature_{ARMATURE:g}.xml"


def served_urdf(venv: Path) -> Path:
    """The URDF the server sends its clients (franka-sim's bundled FR3): the laws' model in tests."""
    found = list((venv / "lib").glob("python3*/site-packages/franka_sim/models/fr3.urdf"))
    if len(found) != 1:
        raise FileNotFoundError(f"{venv}: franka_sim/models/fr3.urdf not found")
    return found[0]


def handshake(timeout: float = 0.0):
    """A connected ``pylibfranka.Robot`` after one ``read_once``, polled until ``timeout`` [s];
    raises the last connection error when it runs out."""
    import pylibfranka

    deadline = time.monotonic() + timeout
    while True:
        try:
            robot = pylibfranka.Robot(HOST, pylibfranka.RealtimeConfig.kIgnore)
            robot.read_once()
            return robot
        except pylibfranka.NetworkException:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)  # a poll interval, not a wait for an event we could observe


class FrankaServer:
    """One franka-sim process on 127.0.0.1:1337, its output in ``log``."""

    def __init__(self, log: Path, *args: str, garbage_q: float | None = None) -> None:
        self.venv = server_venv()
        self.urdf = served_urdf(self.venv)
        self.log = log
        self.args = args
        self.garbage_q = garbage_q  # given: the server publishes q = garbage_q on every joint after ``send_garbage``
        self.process: subprocess.Popen | None = None

    def start(self) -> FrankaServer:
        env = {**os.environ, "FR3_MJCF": str(mjcf_path(self.venv))}
        server = ["-m", "franka_sim.run_server"] if self.garbage_q is None else ["-c", _GARBAGE_SCRIPT]
        if self.garbage_q is not None:
            env.update(GARBAGE_Q=repr(self.garbage_q), GARBAGE_FLAG=str(self._garbage_flag()))
            self._garbage_flag().unlink(missing_ok=True)
        command = [str(self.venv / "bin" / "python"), *server, "--no-gripper", *self.args]
        with open(self.log, "ab") as out:
            self.process = subprocess.Popen(
                command, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
            )
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            if self.process.poll() is not None:
                raise RuntimeError(f"franka-sim exited with {self.process.returncode}; see {self.log}:\n{self.tail()}")
            try:
                del_robot = handshake(timeout=0.0)
                del del_robot  # disconnects
                return self
            except Exception:
                if time.monotonic() > deadline:
                    self.stop()
                    raise RuntimeError(
                        f"franka-sim not ready after {READY_TIMEOUT:g} s; see {self.log}:\n{self.tail()}"
                    ) from None
                time.sleep(0.05)

    def tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def kill(self) -> None:
        """The server dies at once (SIGKILL): a robot that goes away mid-run."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(10)

    def pause(self) -> None:
        """The server stops (SIGSTOP): a robot whose states stop coming, its socket still open."""
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGSTOP)

    def resume(self) -> None:
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGCONT)

    def send_garbage(self) -> None:
        """From now on the server publishes garbage states (a server started with ``garbage_q``)."""
        assert self.garbage_q is not None
        self._garbage_flag().touch()

    def _garbage_flag(self) -> Path:
        return self.log.with_name(self.log.name + ".garbage")

    def stop(self) -> None:
        """SIGCONT (a paused server), SIGINT (its own clean shutdown), then SIGKILL after 10 s."""
        process = self.process
        if process is None or process.poll() is not None:
            return
        self.resume()
        process.send_signal(signal.SIGINT)
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(10)

    def __enter__(self) -> FrankaServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
