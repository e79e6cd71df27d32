"""The status of a run, the same in every table, sweep row and tuning constraint.

Precedence: ``stopped: <reason>`` > ``diverged`` > ``saturated`` > ``chattering`` > ``ok``.

- ``stopped: <reason>``: a driven run the safety layer stopped (or whose robot went away, or
  Ctrl-C): ``metrics["stopped"]`` holds the reason (``nsmc.drivers.safety``).
- ``diverged``: the simulation stopped early (the state left its bounds or went non-finite).
- ``saturated``: on some joint the commanded torque was at or beyond the effort limit in
  force (the URDF's, or the scenario's ``torque_limit``) for more than 5 % of the window's
  steps: the arm then follows the limit, not the law.
- ``chattering``: on some joint whose RMS torque over the window is at least 2 % of the largest
  joint's, more than 10 % of the applied torque's power lies above the chattering band's edge
  (25 Hz by default) over the window. A finger or a light wrist whose torque is tiny beside the
  others' does not decide the run's status (its share stays in the table). The share itself
  stays a metric column; 1 % is the floor of the paper's smoothness claim, 10 % is where a run
  stops counting.
"""

from __future__ import annotations

from collections.abc import Mapping

#: The statuses in precedence order; ``stopped`` is written ``stopped: <reason>`` (``STOPPED_PREFIX``).
STATUSES = ("stopped", "diverged", "saturated", "chattering", "ok")
STOPPED_PREFIX = "stopped: "

#: share of the window's steps at the torque limit above which a run is ``saturated``
SATURATED_SHARE = 0.05
#: share of the torque's power (its mean included: metrics.high_frequency_fraction) above the
#: chattering band's edge above which a run is ``chattering``
CHATTERING_SHARE = 0.10
#: a joint's RMS torque, as a share of the largest joint's, from which its chattering decides the status
DECIDING_TORQUE_SHARE = 0.02


def run_status(metrics: Mapping | None, error: str | None = None) -> str:
    """One of STATUSES for a run's metrics (``compute_metrics``) and its error text, if any
    (``stopped`` with its reason after ``STOPPED_PREFIX``)."""
    if metrics is not None and metrics.get("stopped"):
        return f"{STOPPED_PREFIX}{metrics['stopped']}"
    if error or metrics is None or metrics.get("partial"):
        return "diverged"
    if max(metrics.get("saturated_fraction") or [0.0]) > SATURATED_SHARE:
        return "saturated"
    if max(deciding_hf_fractions(metrics) or [0.0]) > CHATTERING_SHARE:
        return "chattering"
    return "ok"


def status_kind(status: str) -> str:
    """The STATUSES entry of a printed status (``stopped: joint velocity guard`` is ``stopped``)."""
    return "stopped" if status.startswith(STOPPED_PREFIX) else status


def deciding_hf_fractions(metrics: Mapping) -> list[float]:
    """The HF shares of the joints whose RMS torque is at least DECIDING_TORQUE_SHARE of the
    largest joint's (every joint's where the metrics carry no RMS torque)."""
    hf = list(metrics.get("torque_hf_fraction") or [])
    rms = list(metrics.get("rms_torque") or [])
    if len(rms) != len(hf) or not rms:
        return hf
    largest = max(rms)
    return [share for share, r in zip(hf, rms) if r >= DECIDING_TORQUE_SHARE * largest]
