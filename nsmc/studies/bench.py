"""``nsmc bench``: what a control step costs, robot by controller by integrator by plant by engine.

Engines: ``python`` is the Python closed loop (nsmc.sim.simulator) with the given plant;
``compiled`` is the whole loop in C++ (nsmc.sim.compiled_loop) on nsmc's native plant, for the
laws it knows. Both rows of a configuration have the same floor (the same ``aba`` calls).

What is timed: ``simulate()`` alone — the closed loop (sensing, the law,
saturation, the plant with all its substeps, logging, the divergence test) plus building
the Result from the logs — over the whole reference. Building the robot and the reference
(inverse kinematics for the circles) is done once per robot, before, and is not timed.
``simulate`` splits its own time into the law (``ctrl``), the plant (``plant``) and the rest
(``other``). The floor is what the plant's Pinocchio calls alone cost: ``aba`` four times
per RK4 substep (once per Euler substep), replayed on the run's own states in a bare loop,
from C++ for the native plant (``pinocchio``) and through ``pin.aba`` for the Python one
(``pinocchio-py``); twice per ROS2 substep. For a peer plant the floor column holds that simulator's own stepping
cost alone.

Clocks: the machine this runs on may be shared, and a process that waits for a core still
sees wall time pass. So the µs columns are CPU time of the thread that runs the loop
(``time.thread_time``; the loop, the law and the plant all run in it, and a process's clock
would also count threads it has no part in, such as a server a test left running, which can
make the process's CPU time exceed the wall time): ``total`` is measured as CPU time, and
simulate's own wall-clock split into ``ctrl`` and ``plant`` is scaled by the run's CPU/wall
ratio. Two real-time factors: simulated seconds over CPU seconds (what one free core gives)
and over wall seconds (what this run got). The floor is CPU time too.

Every figure is the median over ``reps`` runs; ``spread`` is (max − min)/median of the total.
Peak memory is tracemalloc's peak over one more, untimed run (Python objects and numpy
arrays; Pinocchio's C++ allocations are not seen by it).
"""

from __future__ import annotations

import dataclasses
import importlib
import statistics
import time
import tracemalloc
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.control.controller import Controller
from nsmc.control.registry import controller_class
from nsmc.errors import BadParameter, NsmcError, close_matches
from nsmc.experiment.experiment import load_experiment
from nsmc.results.table import render_csv, render_markdown
from nsmc.robots.chain import chain_robot
from nsmc.robots.robot import Robot
from nsmc.sim import native_build, peers
from nsmc.sim.plant import ABA_CONVENTION, INTEGRATORS, NativePlant, Plant, make_plant
from nsmc.sim.reference import Reference, multisine
from nsmc.sim.scenario import Scenario
from nsmc.sim.simulator import SimOptions, simulate

#: Named robots of the bench and the experiment file that gives their reference and NSMC gains.
NAMED = {
    "planar2": "paper_theorem1",
    "ur5": "ur5_circle",
    "panda": "panda_circle",
    "xarm7": "xarm7_circle",  # URDF damping and dry friction: stiff for RK4 (ROS2's case)
    "z1": "z1_circle",
}
#: The robots whose NSMC RK4 row also runs on the comparison plants (the Python step, the peers)
COMPARED = ("planar2", "ur5", "panda")
DEFAULT_ROBOTS = ("planar2", "ur5", "panda", "chain2", "chain4", "chain8", "chain16", "chain32")
#: The bench's short names of the laws; the default runs the first two.
LAWS = {
    "nsmc": "neuro_sliding_mode",
    "ct": "computed_torque",
    "cti": "computed_torque_integral",
    "pdg": "pd_gravity",
    "smc": "sliding_mode",
    "sl": "slotine_li",
}
CONTROLLERS = tuple(LAWS)
DEFAULT_CONTROLLERS = ("nsmc", "ct")
ENGINES = ("python", "compiled")
#: computed torque's gains everywhere (those of experiments/paper_computed_torque.toml)
CT_GAINS = {"kp": 400.0, "kv": 40.0}
#: NSMC gains for the generated chains: stable for n = 1..32 at T = 1 ms (the chain's light
#: distal links bound K_d; the chains are there for their cost, not their tracking)
CHAIN_NSMC = {"kd": 2.0, "alpha": 5.0, "ki": 0.1, "gamma": 0.1}
#: nsmc's own plants: "pinocchio" is what simulate() uses (the C++ step when it can be built),
#: "pinocchio-py" the Python step it falls back to (same numbers, bit for bit)
OURS = {"pinocchio": make_plant, "pinocchio-py": Plant}
#: the Robotics Toolbox's forward dynamics takes milliseconds a call: its runs are cut short
RTB_STEPS = 300


@dataclasses.dataclass
class Setup:
    """One robot of the bench: its reference, start and the laws' parameters."""

    name: str
    robot: Robot
    reference: Reference
    q0: np.ndarray
    v0: np.ndarray
    laws: dict[str, tuple[str, dict]]  # "nsmc", "ct", ... -> (registry name, parameters)


@dataclasses.dataclass
class Row:
    """One line of the table: medians over the repetitions [µs per control step]."""

    robot: str
    n: int
    controller: str
    integrator: str
    plant: str
    substeps: int
    steps: int
    reps: int
    total: float
    spread: float
    ctrl: float
    plant_us: float
    other: float
    floor: float
    rtf: float
    rtf_wall: float
    peak_mib: float
    dq_vs_pinocchio: float | None = None
    engine: str = "python"

    @property
    def overhead_ratio(self) -> float:
        """(total − floor) / floor: how far the loop is from the Pinocchio calls alone."""
        return (self.total - self.floor) / self.floor if self.floor > 0 else float("nan")


HEADER = (
    "robot",
    "n",
    "controller",
    "integrator",
    "plant",
    "engine",
    "substeps",
    "steps",
    "reps",
    "total [µs/step]",
    "spread",
    "ctrl [µs/step]",
    "plant [µs/step]",
    "other [µs/step]",
    "floor [µs/step]",
    "(total − floor)/floor",
    "real-time factor (CPU)",
    "real-time factor (wall)",
    "peak mem [MiB]",
    "max abs(q − q_pin) [rad]",
)


def _cells(row: Row) -> list[str]:
    dq = "" if row.dq_vs_pinocchio is None else f"{row.dq_vs_pinocchio:.1e}"
    return [
        row.robot,
        str(row.n),
        row.controller,
        row.integrator,
        row.plant,
        row.engine,
        str(row.substeps),
        str(row.steps),
        str(row.reps),
        f"{row.total:.1f}",
        f"{100 * row.spread:.0f} %",
        f"{row.ctrl:.1f}",
        f"{row.plant_us:.1f}",
        f"{row.other:.1f}",
        f"{row.floor:.1f}",
        f"{row.overhead_ratio:.1f}",
        f"{row.rtf:.1f}",
        f"{row.rtf_wall:.1f}",
        f"{row.peak_mib:.2f}",
        dq,
    ]


def table(rows: Sequence[Row]) -> list[list[str]]:
    return [list(HEADER), *(_cells(r) for r in rows)]


# --- robots ------------------------------------------------------------------------------------
def chain_size(name: str) -> int | None:
    """n of a 'chain<n>' name, else None."""
    if name.startswith("chain") and name[5:].isdigit():
        return int(name[5:])
    return None


def check_robots(names: Sequence[str]) -> None:
    for name in names:
        if name not in NAMED and chain_size(name) is None:
            choices = [*NAMED, "chain<n>"]
            raise BadParameter(f"bench: unknown robot '{name}'{close_matches(name, choices)}; choose from {', '.join(choices)}")


def make_setup(name: str, duration: float | None) -> Setup:
    """The robot, reference (built here, untimed) and laws of one bench robot."""
    n = chain_size(name)
    if n is not None:
        robot = chain_robot(n)
        duration = duration or 2.0
        ref = multisine(robot, robot.neutral() + 0.2, 0.2, [0.2, 0.5], duration, 1e-3)
        q0 = pin.integrate(robot.model, ref.q[0], np.full(n, 0.05))
        laws = {"nsmc": ("neuro_sliding_mode", CHAIN_NSMC), "ct": ("computed_torque", CT_GAINS)}
        return Setup(name, robot, ref, q0, np.zeros(n), {**_other_laws(robot, ref, q0, np.zeros(n), False), **laws})
    experiment = load_experiment(NAMED[name])  # a shipped experiment
    if duration is not None:
        experiment.duration = duration
    ref = experiment.reference()
    q0, v0 = experiment.initial_state(ref)
    spec = experiment.controllers[0]
    laws = {"nsmc": (spec.name, spec.params), "ct": ("computed_torque", CT_GAINS)}
    return Setup(name, experiment.robot, ref, q0, v0, {**_other_laws(experiment.robot, ref, q0, v0, name == "planar2"), **laws})


def _other_laws(robot: Robot, ref: Reference, q0: np.ndarray, v0: np.ndarray, defaults: bool) -> dict[str, tuple[str, dict]]:
    """The baselines beyond computed torque: their defaults where they were tuned (planar2), else
    their matched-pole gains (nsmc.control.auto_gains)."""
    from nsmc.control.auto_gains import resolve

    out = {}
    for short in ("cti", "pdg", "smc", "sl"):
        name = LAWS[short]
        out[short] = (name, {} if defaults else resolve(name, robot, ref.q, ref.v, ref.a, q0, v0, ref.dt))
    return out


def _plant_factory(plant: str, robot: Robot, integrator: str) -> Callable[[], object]:
    """A maker of the named plant (fresh per run: plants hold their model's workspace)."""
    if plant in OURS:
        make = OURS[plant]
        return lambda: make(robot, Scenario(), SimOptions(integrator=integrator))
    module = importlib.import_module(peers.PEERS[plant][0])
    if plant == "mujoco":
        return lambda: module.MujocoPlant(robot)
    return lambda: module.RtbPlant(robot)


# --- measuring ---------------------------------------------------------------------------------
def _law(setup: Setup, controller: str) -> Controller:
    name, params = setup.laws[controller]
    return controller_class(name)(**params)


def floor_us(setup: Setup, result, integrator: str, substeps: int, plant: Any) -> float:  # Any: the plants are duck-typed
    """CPU µs per control step of the plant's own dynamics calls alone, on the run's states.

    Each plant's calls are made the way it makes them: the native plant's ``aba`` from C++,
    the Python plant's ``pin.aba`` (and the toolbox's ``accel``) from Python, MuJoCo's
    ``mj_step`` from Python.
    """
    steps = result.t.size - 1
    calls = {"rk4": 4, "rosenbrock": 2, "euler": 1}[integrator] * substeps
    if isinstance(plant, NativePlant):
        tic = time.thread_time()
        plant.aba_loop(result.q[:-1], result.v[:-1], result.tau[:-1], calls)
        return (time.thread_time() - tic) / steps * 1e6
    q, v, tau = list(result.q[:-1]), list(result.v[:-1]), list(result.tau[:-1])
    if hasattr(plant, "toolbox_robot"):  # the toolbox's accel, as often as aba would be called
        accel = plant.toolbox_robot.accel
        tic = time.thread_time()
        for k in range(steps):
            for _ in range(calls):
                accel(q[k], v[k], tau[k])
        return (time.thread_time() - tic) / steps * 1e6
    if isinstance(plant, Plant):
        model, data, aba = setup.robot.model, setup.robot.model.createData(), pin.aba
        tic = time.thread_time()
        for k in range(steps):
            for _ in range(calls):
                aba(model, data, q[k], v[k], tau[k], ABA_CONVENTION)
        return (time.thread_time() - tic) / steps * 1e6
    import mujoco  # the MuJoCo plant: mj_step alone, substeps times per control step

    model, data = plant.model, plant.data
    tic = time.thread_time()
    for _ in range(steps):
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return (time.thread_time() - tic) / steps * 1e6


@dataclasses.dataclass(eq=False)
class Config:
    """One configuration to time, and its samples (µs per step, one per repetition)."""

    setup: Setup
    controller: str
    integrator: str
    plant: str
    reps: int
    engine: str = "python"
    samples: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    q: np.ndarray | None = None  # the last run's joint trajectory
    substeps: int = 0  # plant steps per control period, as simulate chose them
    error: str | None = None

    @property
    def reference(self) -> Reference:
        return _head(self.setup.reference, RTB_STEPS) if self.plant == "rtb" else self.setup.reference

    def _run(self):
        plant = _plant_factory(self.plant, self.setup.robot, self.integrator)()  # the compiled loop's floor: its aba_loop
        law = _law(self.setup, self.controller)
        options = SimOptions(integrator=self.integrator, engine=self.engine)
        given = plant if self.engine == "python" else None  # the compiled loop steps its own C++ plant
        tic, tic_cpu = time.perf_counter(), time.thread_time()
        result = simulate(self.setup.robot, law, self.reference, self.setup.q0, v0=self.setup.v0, options=options, plant=given)
        return result, time.perf_counter() - tic, time.thread_time() - tic_cpu, plant

    def run_once(self) -> None:
        """One timed repetition (and the floor on its states)."""
        result, wall, cpu, plant = self._run()
        steps = result.t.size - 1
        timing = result.meta["timing"]
        scale = cpu / wall  # the share of the wall time this process was on a core
        for key, value in (
            ("total", cpu / steps * 1e6),
            ("ctrl", scale * timing["controller"] / steps * 1e6),
            ("plant", scale * timing["plant"] / steps * 1e6),
            ("rtf", float(result.t[-1]) / cpu),
            ("rtf_wall", float(result.t[-1]) / wall),
            ("floor", floor_us(self.setup, result, self.integrator, result.meta["simulation"]["substeps_used"], plant)),
        ):
            self.samples.setdefault(key, []).append(value)
        self.q = result.q
        self.substeps = result.meta["simulation"]["substeps_used"]

    def peak_memory(self) -> float:
        """tracemalloc's peak over one untimed run [MiB]."""
        tracemalloc.start()
        try:
            self._run()
            return tracemalloc.get_traced_memory()[1] / 2**20
        finally:
            tracemalloc.stop()

    def row(self, reference_q: np.ndarray | None = None) -> Row:
        med = {key: statistics.median(values) for key, values in self.samples.items()}
        totals = self.samples["total"]
        dq = None
        if reference_q is not None and self.q is not None:
            rows = min(reference_q.shape[0], self.q.shape[0])
            dq = float(np.max(np.abs(self.q[:rows] - reference_q[:rows])))
        return Row(
            robot=self.setup.name,
            n=self.setup.robot.n,
            controller=self.controller,
            integrator=self.integrator,
            plant=self.plant,
            substeps=self.substeps,
            steps=self.reference.t.size - 1,
            reps=len(totals),
            total=med["total"],
            spread=(max(totals) - min(totals)) / med["total"],
            ctrl=med["ctrl"],
            plant_us=med["plant"],
            other=med["total"] - med["ctrl"] - med["plant"],
            floor=med["floor"],
            rtf=med["rtf"],
            rtf_wall=med["rtf_wall"],
            peak_mib=self.peak_memory(),
            dq_vs_pinocchio=dq,
            engine=self.engine,
        )


def _head(ref: Reference, steps: int) -> Reference:
    """The first ``steps`` periods of a reference."""
    k = min(steps, ref.t.size - 1) + 1
    return Reference(ref.t[:k], ref.q[:k], ref.v[:k], ref.a[:k], ref.p[:k], ref.kind)


# --- the whole bench ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class BenchOptions:
    """What ``nsmc bench`` runs; ``duration`` None takes each experiment's (chains: 2 s)."""

    robots: tuple[str, ...] = DEFAULT_ROBOTS
    controllers: tuple[str, ...] = DEFAULT_CONTROLLERS
    integrators: tuple[str, ...] = INTEGRATORS
    engines: tuple[str, ...] = ENGINES
    reps: int = 5
    duration: float | None = None
    peers: bool = True

    def __post_init__(self) -> None:
        check_robots(self.robots)
        for value, allowed, what in (
            (self.controllers, CONTROLLERS, "controller"),
            (self.integrators, INTEGRATORS, "integrator"),
            (self.engines, ENGINES, "engine"),
        ):
            for item in value:
                if item not in allowed:
                    raise BadParameter(f"bench: unknown {what} '{item}'; choose from {', '.join(allowed)}")
        if self.reps < 1:
            raise BadParameter(f"bench: reps must be at least 1, got {self.reps}")
        if self.duration is not None and self.duration <= 0:
            raise BadParameter(f"bench: duration must be positive, got {self.duration}")


QUICK = BenchOptions(robots=("planar2", "chain2", "chain8"), integrators=("rk4",), reps=2, duration=0.5)


def run_bench(options: BenchOptions, report: Callable[[str], None] = print) -> list[Row]:
    """Every configuration of ``options``, in each engine (the compiled one where it runs: the
    native build present, plant "pinocchio"); on planar2, ur5 and panda (NSMC, RK4) also the
    comparison plants in the Python loop: the Python step ("pinocchio-py", when "pinocchio" is
    the native one) and the peers that are installed.

    The repetitions go round robin over all configurations (one run of each, then the next
    round), so a burst of load from other work on the machine lands on many rows a little,
    not on one row entirely; the medians then compare like with like.
    """
    native = native_build.plant_module() is not None
    report(f"plant 'pinocchio' is nsmc's {'native C++' if native else 'Python'} step")
    engines = [e for e in options.engines if e == "python" or native]
    if len(engines) < len(options.engines):
        report("engine 'compiled' left out: no native build (`nsmc build`)")
    comparisons = [*(["pinocchio-py"] if native else []), *peers.available()] if options.peers else []
    configs: list[Config] = []
    for name in options.robots:
        setup = make_setup(name, options.duration)  # references (IK) built here, untimed
        for controller in options.controllers:
            for integrator in options.integrators:
                for engine in engines:
                    configs.append(Config(setup, controller, integrator, "pinocchio", options.reps, engine))
                if controller != "nsmc" or integrator != "rk4" or name not in COMPARED or "python" not in engines:
                    continue
                for peer in comparisons:
                    if peer == "rtb" and name != "planar2":
                        continue  # the toolbox's dynamics: the planar arm only (ms per call)
                    configs.append(Config(setup, controller, integrator, peer, options.reps if peer != "rtb" else 1))
    for rep in range(options.reps):
        report(f"round {rep + 1}/{options.reps}: {sum(c.error is None and rep < c.reps for c in configs)} runs")
        for config in configs:
            if config.error is not None or rep >= config.reps:
                continue
            try:
                config.run_once()
            except (NsmcError, ImportError) as exc:  # diverged, unsupported or a broken peer: reported, not timed
                config.error = str(exc)
                report(
                    f"  {config.setup.name} {config.controller} {config.integrator} {config.plant} {config.engine}: left out ({exc})"
                )
    rows = []
    for config in configs:
        if config.error is not None:
            continue
        ours = next(
            (
                c
                for c in configs
                if c.plant == "pinocchio"
                and c.engine == "python"
                and (c.setup, c.controller, c.integrator) == (config.setup, config.controller, config.integrator)
            ),
            None,
        )
        versus = config.plant != "pinocchio" or config.engine != "python"  # the peers and the compiled loop against ours
        rows.append(config.row(ours.q if versus and ours is not None else None))
        report(_line(rows[-1]))
    return rows


def _line(row: Row) -> str:
    return (
        f"  {row.robot:<8} {row.controller:<4} {row.integrator:<10} x{row.substeps:<4} {row.plant:<12} {row.engine:<8} {row.total:8.1f} µs/step "
        f"(ctrl {row.ctrl:.1f}, plant {row.plant_us:.1f}, floor {row.floor:.1f})  RTF {row.rtf:.1f} (wall {row.rtf_wall:.1f})"
    )


def write(rows: Sequence[Row], folder: Path, figure: bool = True) -> list[Path]:
    """bench.csv, bench.md and, with chains in the table, bench_vs_n.png in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    cells = table(rows)
    paths = [folder / "bench.csv", folder / "bench.md"]
    paths[0].write_text(render_csv(cells))
    paths[1].write_text(render_markdown(cells))
    chains = [r for r in rows if chain_size(r.robot) is not None and r.plant == "pinocchio" and r.engine == "python"]
    if figure and chains:
        paths.append(_figure(chains, folder / "bench_vs_n.png"))
    return paths


def _figure(rows: Sequence[Row], path: Path) -> Path:
    """µs per step against n for the RK4 rows: NSMC solid, computed torque dashed."""
    from nsmc.results.plots import subplots  # matplotlib only when a figure is drawn

    fig, ax = subplots(figsize=(6.4, 4.2))
    rk4 = [r for r in rows if r.integrator == "rk4"] or list(rows)
    floor_drawn = False
    for controller, style in (("nsmc", "-"), ("ct", "--")):
        group = sorted((r for r in rk4 if r.controller == controller), key=lambda r: r.n)
        if not group:
            continue
        n = [r.n for r in group]
        name = "NSMC" if controller == "nsmc" else "computed torque"
        ax.plot(n, [r.total for r in group], "o" + style, color="C0", label=f"{name}: whole step")
        ax.plot(n, [r.ctrl for r in group], "s" + style, color="C1", label=f"{name}: controller")
        ax.plot(n, [r.plant_us for r in group], "^" + style, color="C2", label=f"{name}: plant")
        if not floor_drawn:
            ax.plot(n, [r.floor for r in group], "v:", color="C3", label="floor: Pinocchio's aba calls alone")
            if controller == "nsmc":  # a guide: what linear growth of the controller would look like
                ax.plot(n, [group[0].ctrl * k / n[0] for k in n], color="0.6", lw=1, label="∝ n (from the controller at n = 2)")
            floor_drawn = True
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("joints n (generated serial chain)")
    ax.set_ylabel("CPU µs per 1 ms control step (median)")
    ax.set_title(f"cost of one control step against n ({rk4[0].integrator.upper()})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def growth_exponents(rows: Sequence[Row], field: str = "ctrl") -> list[tuple[int, int, float]]:
    """Between successive chain sizes, log(cost ratio)/log(n ratio): 1 is linear growth."""
    group = sorted((r for r in rows if chain_size(r.robot) is not None), key=lambda r: r.n)
    return [
        (a.n, b.n, float(np.log(getattr(b, field) / getattr(a, field)) / np.log(b.n / a.n))) for a, b in zip(group, group[1:])
    ]
