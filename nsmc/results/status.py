"""The status of a run, the same in every table, sweep row and tuning constraint.

Precedence: ``stopped: <reason>`` > ``diverged`` > ``saturated`` > ``chattering`` > ``ok``.

- ``stopped: <reason>``: a driven run the safety layer stopped (or whose robot went away, or
  Ctrl-C): ``metrics["stopped"]`` holds the reason (``nsmc.drivers.safety``).
- ``diverged``: the simulation stopped early (the state left its bounds or went non-finite).
- ``saturated``: on some joint the commanded torque was at or beyond the effort limit in
  force (the URDF's, or the scenario's ``torque_limit``) for more than 5 % of the window's
  steps: the arm then follows the limit, not the law.
- ``chattering``: on some joint more than 10 % of the applied torque's power lies above the
  chattering band's edge (25 Hz by default) over the window. The share itself stays a metric
  column; 1 % is the floor of the paper's smoothness claim, 10 % is where a run stops counting.
"""

from __future__ import annotations

from collections.abc import Mapping

STATUSES = ("diverged", "saturated", "chattering", "ok")

#: share of the window's steps at the torque limit above which a run is ``saturated``
SATURATED_SHARE = 0.05
#: share of the torque's power above the chattering band's edge above which a run is ``chattering``
CHATTERING_SHARE = 0.10


def run_status(metrics: Mapping | None, error: str | None = None) -> str:
    """One of STATUSES for a run's metrics (``compute_metrics``) and its error text, if any."""
    if metrics is not None and metrics.get("stopped"):
        return f"stopped: {metrics['stopped']}"
    if error or metrics is None or metrics.get("partial"):
        return "diverged"
    if max(metrics.get("saturated_fraction") or [0.0]) > SATURATED_SHARE:
        return "saturated"
    if max(metrics.get("torque_hf_fraction") or [0.0]) > CHATTERING_SHARE:
        return "chattering"
    return "ok"
