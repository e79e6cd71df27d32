"""The safety layer, always on, in front of every driver.

Every torque goes through it: clipped to the joint effort limits, then rate-limited to the
robot's published torque rate (one period's worth of change per tick), each clip counted.
Every state read goes through its trips, any of which stops the robot through the driver's
own stop and ends the run ``stopped: <reason>`` with every sample kept:

- a joint position within ``position_margin`` of its URDF limit;
- a joint speed above ``velocity_share`` of its URDF limit;
- the end effector out of the Cartesian ``workspace`` box;
- ``late_ticks`` late ticks in a row (a tick is late when the robot's clock moved more than
  1.5 periods), or one gap longer than ``max_gap``: the watchdog on the loop's period;
- divergence: a joint more than ``max_tracking_error`` from the reference it tracks;
- a non-finite state or torque (NaN).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pinocchio as pin

from nsmc.drivers.driver import Driver
from nsmc.errors import BadParameter, DriveStopped
from nsmc.robots.robot import Robot

#: a tick is late when the robot's clock moved more than this many nominal periods
LATE_FACTOR = 1.5


@dataclasses.dataclass(frozen=True)
class SafetySettings:
    """The trips' thresholds ([hardware] keys of an experiment file, same names).

    position_margin: [rad] kept from each URDF joint limit; velocity_share: of the URDF
    speed limit; workspace: ((x, y, z) low, (x, y, z) high) [m] of the end effector in the
    base frame; late_ticks: late ticks in a row that trip the watchdog; max_gap: [s] one gap
    on the robot's clock that trips it at once; max_tracking_error: [rad] on any joint, the
    divergence trip; torque_rate: [N m/s] per joint (0: the driver's published limit).
    """

    position_margin: float = 0.05
    velocity_share: float = 0.9
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = ((-0.9, -0.9, 0.05), (0.9, 0.9, 1.3))
    late_ticks: int = 10
    max_gap: float = 0.05
    max_tracking_error: float = 0.25
    torque_rate: float = 0.0

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str) -> SafetySettings:
        """Settings from a [hardware] table's safety keys (others are the caller's)."""
        fields = {f.name for f in dataclasses.fields(cls)}
        values = {k: v for k, v in table.items() if k in fields}
        if "workspace" in values:
            box = values["workspace"]
            if not (
                isinstance(box, list | tuple) and len(box) == 2 and all(isinstance(c, list | tuple) and len(c) == 3 for c in box)
            ):
                raise BadParameter(
                    f"{where}: key 'workspace' must be [[x, y, z], [x, y, z]] (low and high corners) [m], got {box!r}"
                )
            values["workspace"] = (tuple(float(x) for x in box[0]), tuple(float(x) for x in box[1]))
        settings = cls(**values)
        settings.check(where)
        return settings

    def check(self, where: str = "safety") -> None:
        low, high = np.array(self.workspace[0], dtype=float), np.array(self.workspace[1], dtype=float)
        problems = [
            ("position_margin", self.position_margin >= 0, ">= 0 [rad]"),
            ("velocity_share", 0 < self.velocity_share <= 1, "in (0, 1]"),
            ("workspace", bool(np.all(low < high)), "low corner below the high one on every axis"),
            ("late_ticks", isinstance(self.late_ticks, int) and self.late_ticks >= 1, "an integer >= 1"),
            ("max_gap", self.max_gap > 0, "> 0 [s]"),
            ("max_tracking_error", self.max_tracking_error > 0, "> 0 [rad]"),
            ("torque_rate", self.torque_rate >= 0, ">= 0 [N m/s] (0: the driver's limit)"),
        ]
        for key, ok, need in problems:
            value = getattr(self, key)
            if not ok or (isinstance(value, float) and not math.isfinite(value)):
                raise BadParameter(f"{where}: key '{key}' must be {need}, got {value!r}")


class SafetyLayer:
    """The layer for one robot model and driver; ``guard`` wraps the driver for one phase."""

    def __init__(self, robot: Robot, driver: Driver, settings: SafetySettings | None = None) -> None:
        self.robot, self.driver = robot, driver
        self.settings = settings = settings or SafetySettings()
        model = robot.model
        self.effort = robot.effort_limit
        self.inside = np.nextafter(self.effort, 0.0)  # the largest |τ| strictly below the limit
        rate = driver.torque_rate_limit if settings.torque_rate == 0 else np.full(robot.n, settings.torque_rate)
        self.step = rate * driver.period  # the most τ may change in one tick [N m]
        margin = settings.position_margin
        finite = np.isfinite(model.lowerPositionLimit) & np.isfinite(model.upperPositionLimit)
        self.q_low = np.where(finite, model.lowerPositionLimit + margin, -np.inf)
        self.q_high = np.where(finite, model.upperPositionLimit - margin, np.inf)
        self.v_max = settings.velocity_share * robot.velocity_limit
        self.box_low, self.box_high = np.array(settings.workspace[0]), np.array(settings.workspace[1])
        self.data = model.createData()
        # the bounds of check_state's stacked vector (q, q̇, end effector, tracking error)
        self.low_state = np.concatenate((self.q_low, -self.v_max, self.box_low))
        self.high_state = np.concatenate((self.q_high, self.v_max, self.box_high))
        self.low_all = np.concatenate((self.low_state, np.full(robot.n, -settings.max_tracking_error)))
        self.high_all = np.concatenate((self.high_state, np.full(robot.n, settings.max_tracking_error)))
        self.last_tau = np.zeros(robot.n)  # what the robot holds: zero when torque control starts
        self.clipped = np.zeros(robot.n, dtype=int)  # ticks at the effort limit, per joint
        self.rate_limited = np.zeros(robot.n, dtype=int)  # ticks at the rate limit, per joint
        self.late = 0  # late ticks over every phase
        self.compute: list[float] = []  # per tick: from the state read to the torque sent [s]

    def position(self, q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.robot.model, self.data, q)
        return pin.updateFramePlacement(self.robot.model, self.data, self.robot.ee_frame_id).translation

    def check_state(self, q: np.ndarray, v: np.ndarray, q_ref: np.ndarray | None) -> str | None:
        """The reason a state trips the layer, or None. Every guard in one vector test on the
        way through (state, end effector and error stacked against their bounds; a NaN fails
        it); the reason is worked out only on a trip."""
        p = self.position(q)
        if q_ref is None:
            x, low, high = np.concatenate((q, v, p)), self.low_state, self.high_state
        else:
            error = pin.difference(self.robot.model, q_ref, q)
            x, low, high = np.concatenate((q, v, p, error)), self.low_all, self.high_all
        if np.maximum(x - high, low - x).max() <= 0.0:
            return None
        return self._reason(q, v, q_ref)

    def _reason(self, q: np.ndarray, v: np.ndarray, q_ref: np.ndarray | None) -> str:
        names = self.robot.dof_names
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            return "non-finite state (NaN)"
        low, high = q < self.q_low, q > self.q_high
        if low.any() or high.any():
            j = int(np.argmax(low | high))
            bound = self.q_low[j] if low[j] else self.q_high[j]
            return f"joint position guard: '{names[j]}' at {q[j]:.4f} rad, past {bound:.4f} rad"
        fast = np.abs(v) > self.v_max
        if fast.any():
            j = int(np.argmax(fast))
            return f"joint velocity guard: '{names[j]}' at {v[j]:.4f} rad/s, over {self.v_max[j]:.4f} rad/s"
        p = self.position(q)
        if np.any(p < self.box_low) or np.any(p > self.box_high):
            return f"workspace box: end effector at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m"
        assert q_ref is not None
        error = np.abs(pin.difference(self.robot.model, q_ref, q))
        j = int(np.argmax(error))
        return f"divergence: '{names[j]}' {error[j]:.4f} rad from the reference (limit {self.settings.max_tracking_error:g} rad)"

    def filter(self, tau: np.ndarray) -> np.ndarray:
        """τ clipped to the effort limits, then to one tick's rate from the last τ sent; each
        joint-tick at the limit and each one rate-limited counted."""
        if np.maximum(np.abs(tau) - self.inside, np.abs(tau - self.last_tau) - self.step).max() <= 0.0:
            self.last_tau = tau  # the usual tick: nothing to clip (a NaN fails the test)
            return tau
        if not np.all(np.isfinite(tau)):
            raise DriveStopped("non-finite torque (NaN) from the law")
        clipped = np.minimum(np.maximum(tau, -self.effort), self.effort)
        self.clipped += np.abs(clipped) >= self.effort  # at the limit (the loop may have clipped it already)
        low, high = self.last_tau - self.step, self.last_tau + self.step
        limited = np.minimum(np.maximum(clipped, low), high)
        self.rate_limited += limited != clipped
        self.last_tau = limited
        return limited

    def guard(
        self, reference: Callable[[float], np.ndarray] | None = None, end: float = np.inf, hand_over: bool = False
    ) -> Guarded:
        """The driver behind this layer for one phase; ``reference(t)`` gives the q_d the
        divergence trip compares with (None: no divergence trip in this phase). With
        ``hand_over``, the loop's stop after a tick at or past ``end`` [s] leaves the robot in
        torque control for the next phase; any other stop stops it."""
        return Guarded(self, reference, end, hand_over)

    def report(self, first_tick: int = 0) -> dict[str, Any]:
        """Counts (every phase so far) and per-tick compute (from tick ``first_tick`` of the
        layer's life: a phase's own), for meta.json."""
        compute = np.array(self.compute[first_tick:]) * 1e6
        quantiles = np.percentile(compute, [50, 99]) if compute.size else [float("nan")] * 2
        return {
            "settings": {
                k: (list(map(list, v)) if k == "workspace" else v) for k, v in dataclasses.asdict(self.settings).items()
            },
            "clipped_ticks": self.clipped.tolist(),
            "rate_limited_ticks": self.rate_limited.tolist(),
            "late_ticks": self.late,
            "tick_compute_us": {
                "p50": float(quantiles[0]),
                "p99": float(quantiles[1]),
                "max": float(compute.max()) if compute.size else float("nan"),
                "ticks": int(compute.size),
            },
        }


class Guarded:
    """The driver behind the safety layer (a ``LoopPlant``): every read checked, every torque
    filtered; the clock starts at 0 at the phase's first read."""

    def __init__(self, layer: SafetyLayer, reference, end: float = np.inf, hand_over: bool = False) -> None:
        self.layer, self.reference = layer, reference
        self.end, self.hand_over = end - 0.5 * layer.driver.period, hand_over
        self.driver = layer.driver
        self.period = self.driver.period
        self.origin: float | None = None
        self.last_t = 0.0
        self.late_in_a_row = 0
        self.sent: list[np.ndarray] = []  # the torques the robot received, one per tick
        self.first_tick = len(layer.compute)  # this phase's ticks in the layer's compute log
        self.read_at = 0.0

    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        t, q, v = self.driver.read()
        self.read_at = time.perf_counter()
        if self.origin is None:
            self.origin = t
        t -= self.origin
        layer = self.layer
        gap = t - self.last_t
        if self.sent and gap > LATE_FACTOR * self.period:
            layer.late += 1
            self.late_in_a_row += 1
            if gap > layer.settings.max_gap:
                raise DriveStopped(
                    f"watchdog: one tick {gap * 1e3:.1f} ms after the last (limit {layer.settings.max_gap * 1e3:g} ms)"
                )
            if self.late_in_a_row >= layer.settings.late_ticks:
                raise DriveStopped(f"watchdog: {self.late_in_a_row} late ticks in a row")
        else:
            self.late_in_a_row = 0
        self.last_t = t
        reason = layer.check_state(q, v, self.reference(t) if self.reference is not None else None)
        if reason is not None:
            raise DriveStopped(reason)
        return t, q, v

    def write(self, tau: np.ndarray) -> None:
        applied = self.layer.filter(np.asarray(tau, dtype=float))
        self.layer.compute.append(time.perf_counter() - self.read_at)  # the law and this layer, not the send
        self.driver.write(applied)
        self.sent.append(applied)

    def stop(self) -> None:
        if self.hand_over and self.last_t >= self.end:
            return  # the phase ended on its last tick: the next one drives on
        self.driver.stop()
