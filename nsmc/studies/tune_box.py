"""A law's search box in ``nsmc tune``: each gain's multiplier range, widened where the best sits at a bound.

Every law starts in the same box, ``[tune] low`` to ``high`` (×0.1 to ×10) on the matched gains
at its unscaled poles (``nsmc.studies.tune``). After its budget, where the best trial's
multiplier of a gain lies within ``EDGE`` of a bound (a share of the range's log span), that
side of the range grows by the first range's own span in log terms (×10 → ×100 for the
default) and the study resumes for ``WIDEN_TRIALS`` of the budget more, until the best is
inside every range or the range has grown ``[tune] widenings`` times. A range that grew past
a bound the law cannot use ends with the best inside it: what the trials beyond the first
bound gave (how many were ``ok``) says why (the law chatters, saturates or diverges there).

The box is a function of the law's complete trials alone (:func:`law_box` replays the rule on
them), so an interrupted tune resumes into the same box, and the report reads it back.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

#: the best multiplier is "at" a bound within this share of its range's log span
EDGE = 0.05
#: each widening runs this share of the budget more (at least one trial)
WIDEN_TRIALS = 0.5


@dataclasses.dataclass
class Box:
    """Where a law's search stands: each gain's range, the trials it needs in all, how many
    times it grew, and (once its trials are done) why it stopped."""

    ranges: dict[str, tuple[float, float]]
    budget: int
    widened: int
    stopped: str | None  #: None while trials are still due

    def describe(self, trials: Sequence, first: tuple[float, float]) -> dict[str, str]:
        """Per gain, its final range and, where it grew, what the trials beyond the first bound gave."""
        out = {}
        for name, (low, high) in self.ranges.items():
            text = f"×{low:.3g}–×{high:.3g}"
            beyond = [t for t in trials if not first[0] <= t.params[name] <= first[1]]
            if (low, high) != first:
                ok = sum(t.user_attrs.get("not_ok", 0) == 0 for t in beyond)
                text += f" (beyond ×{first[0]:g}–×{first[1]:g}: {ok} of {len(beyond)} trials ok)"
            out[name] = text
        return out


def at_edges(multipliers: dict[str, float], ranges: dict[str, tuple[float, float]]) -> dict[str, str]:
    """The gains whose multiplier sits at a bound of its range: name -> 'low' or 'high'."""
    out = {}
    for name, value in multipliers.items():
        low, high = ranges[name]
        edge = EDGE * math.log(high / low)
        if math.log(value / low) <= edge:
            out[name] = "low"
        elif math.log(high / value) <= edge:
            out[name] = "high"
    return out


def widened(ranges: dict[str, tuple[float, float]], edges: dict[str, str], step: float) -> dict[str, tuple[float, float]]:
    """``ranges`` with each side in ``edges`` moved out by the factor ``step``."""
    out = dict(ranges)
    for name, side in edges.items():
        low, high = ranges[name]
        out[name] = (low / step, high) if side == "low" else (low, high * step)
    return out


def best_trial(trials: Sequence):
    """The feasible trial of lowest value (the earliest of equals); else the least infeasible
    one (fewest draws not ok, then lowest value); None when there is no trial."""
    if not trials:
        return None
    return min(trials, key=lambda t: (t.user_attrs.get("not_ok", 0) > 0, t.user_attrs.get("not_ok", 0), t.value, t.number))


def law_box(trials: Sequence, names: Sequence[str], tune: Any) -> Box:
    """The box implied by a law's complete ``trials`` (in the order they ran): the first
    ``tune.trials`` in ``[tune.low, tune.high]`` for every gain, then one widening per budget
    share while the best so far (``best_trial``: feasible trials first) sits at a bound."""
    ranges = {name: (tune.low, tune.high) for name in names}
    step = math.sqrt(tune.high / tune.low)
    budget, grown = tune.trials, 0
    while len(trials) >= budget:
        best = best_trial(trials[:budget])
        edges = at_edges({name: float(best.params[name]) for name in names}, ranges)
        if not edges:
            return Box(ranges, budget, grown, f"inside after {grown} widening(s)" if grown else "inside")
        if grown >= tune.widenings:
            return Box(ranges, budget, grown, f"at a bound after {grown} widening(s), the limit ([tune] widenings)")
        ranges = widened(ranges, edges, step)
        grown += 1
        budget += max(1, math.ceil(WIDEN_TRIALS * tune.trials))
    return Box(ranges, budget, grown, None)
