"""The safety layer in front of every driver: clipping, rate limiting, each trip's reason.

A driver that integrates the served robot's dynamics (no network) stands behind the layer;
the end-to-end trips against a simulated Franka are in tests/test_franka_drive.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from nsmc.drivers.safety import SafetyLayer, SafetySettings
from nsmc.errors import BadParameter, DriveStopped
from nsmc.robots.robot import load_robot


class Bench:
    """The driver members the layer reads (period, torque rate) and a state to serve."""

    period = 1e-3

    def __init__(self, n: int, rate: float = 1000.0) -> None:
        self.torque_rate_limit = np.full(n, rate)
        self.sent: list[np.ndarray] = []
        self.t, self.q, self.v = 0.0, None, None
        self.stopped = False

    def read(self):
        self.t += self.period
        return self.t, self.q, self.v

    def write(self, tau):
        self.sent.append(tau)

    def stop(self):
        self.stopped = True


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


def q_mid(robot):
    """A posture inside every default guard: the end effector at (0.64, 0.11, 0.48) m."""
    return np.array([0.0, -1.2, 1.0, -1.4, -1.57, 0.0])


def test_clipping_and_rate_limiting_are_counted(ur5):
    layer = SafetyLayer(ur5, Bench(ur5.n))
    limit = ur5.effort_limit
    big = 2 * limit
    out = [layer.filter(big) for _ in range(3)]
    np.testing.assert_allclose(out[0], np.minimum(big, 1.0))  # 1 N m per 1 ms tick from rest
    np.testing.assert_allclose(out[2], np.minimum(big, 3.0))
    # the law asked beyond the limit: clipped, and the step from rest rate-limited, each tick
    assert layer.rate_limited.tolist() == [3] * ur5.n and layer.clipped.tolist() == [3] * ur5.n
    layer.last_tau = limit.copy()  # at the limit already: clipped, not rate-limited
    np.testing.assert_allclose(layer.filter(big), limit)
    assert layer.clipped.tolist() == [4] * ur5.n and layer.rate_limited.tolist() == [3] * ur5.n
    small = limit / 2 + 0.5
    layer.last_tau = limit / 2
    assert layer.filter(small) is small  # the usual tick passes untouched
    with pytest.raises(DriveStopped, match="non-finite torque"):
        layer.filter(np.full(ur5.n, np.nan))


@pytest.mark.parametrize(
    ("change", "settings", "reason"),
    [
        (lambda q, v: (q, v), SafetySettings(), None),
        (lambda q, v: (q + np.r_[0, 0, 0, 0, 0, 10.0], v), SafetySettings(), "joint position guard: 'wrist_3_joint'"),
        (lambda q, v: (q, v + np.r_[0, 3.2, 0, 0, 0, 0]), SafetySettings(), "joint velocity guard: 'shoulder_lift_joint'"),
        (lambda q, v: (q, v), SafetySettings(workspace=((5, 5, 5), (6, 6, 6))), "workspace box"),
        (lambda q, v: (q + np.r_[0.3, 0, 0, 0, 0, 0], v), SafetySettings(), "divergence: 'shoulder_pan_joint' 0.3000 rad"),
        (lambda q, v: (q, v * np.nan), SafetySettings(), "non-finite state (NaN)"),
    ],
)
def test_each_trip_names_its_reason(ur5, change, settings, reason):
    layer = SafetyLayer(ur5, Bench(ur5.n), settings)
    q0 = q_mid(ur5)
    q, v = change(q0.copy(), np.zeros(ur5.n))
    found = layer.check_state(q, v, q0)
    assert found is None if reason is None else found.startswith(reason), found


def test_the_watchdog_trips_on_late_ticks_in_a_row(ur5):
    bench = Bench(ur5.n)
    bench.q, bench.v = q_mid(ur5), np.zeros(ur5.n)
    layer = SafetyLayer(ur5, bench, SafetySettings(late_ticks=3))
    guarded = layer.guard()
    guarded.read()
    guarded.write(np.zeros(ur5.n))
    bench.period = 2e-3  # every tick now comes two periods after the last (the layer's period stays 1 ms)
    for _ in range(2):
        guarded.read()
        guarded.write(np.zeros(ur5.n))
    with pytest.raises(DriveStopped, match="watchdog: 3 late ticks in a row"):
        guarded.read()
    assert layer.late == 3
    again = layer.guard()  # a new phase
    again.read()
    again.write(np.zeros(ur5.n))
    bench.period = 0.2
    with pytest.raises(DriveStopped, match="watchdog: one tick 200.0 ms after the last"):
        again.read()


def test_hand_over_stops_only_after_the_phase_s_last_tick(ur5):
    bench = Bench(ur5.n)
    bench.q, bench.v = q_mid(ur5), np.zeros(ur5.n)
    layer = SafetyLayer(ur5, bench)
    guarded = layer.guard(end=0.002, hand_over=True)
    guarded.read()
    guarded.stop()  # a stop before the end (a trip, Ctrl-C): the robot stops
    assert bench.stopped
    bench.stopped = False
    guarded.read(), guarded.read()
    guarded.stop()  # after the last tick: the next phase drives on
    assert not bench.stopped


def test_settings_from_a_hardware_table():
    settings = SafetySettings.from_table({"position_margin": 0.1, "workspace": [[-1, -1, 0], [1, 1, 2]], "host": "x"}, "f.toml")
    assert settings.position_margin == 0.1 and settings.workspace == ((-1.0, -1.0, 0.0), (1.0, 1.0, 2.0))
    with pytest.raises(BadParameter, match=r"f.toml: \[hardware\]: key 'velocity_share' must be in \(0, 1\]"):
        SafetySettings.from_table({"velocity_share": 1.5}, "f.toml: [hardware]")
    with pytest.raises(BadParameter, match="key 'workspace' must be"):
        SafetySettings.from_table({"workspace": [1, 2]}, "f.toml")
