"""The legend drawn over the 3D view: one line per run (ghost colour, trail colour, label) and
the desired path. ``replay.html`` embeds it; the live viewer's page (``nsmc view``, ``nsmc run
--view``) loads it from its server once the scene is built."""

from __future__ import annotations

import html
from collections.abc import Sequence

#: the legend box, top left over the viewer
CSS = """#nsmc-legend { position: absolute; left: 10px; top: 10px; padding: 6px 10px; font: 14px sans-serif;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; }
#nsmc-legend span { display: inline-block; width: 12px; height: 12px; margin-right: 6px; border-radius: 2px; }
#nsmc-legend .line { border-top: 2px solid #000; height: 0; vertical-align: middle; background: none; }"""


def contents(title: str, legend: Sequence[tuple[str, str, str]]) -> str:
    """The inside of ``<div id="nsmc-legend">`` for ``Scene.legend()``'s (label, robot, trail)."""
    items = "".join(
        f'<div><span style="background:{robot}"></span><span class="line" style="border-color:{trail}"></span>'
        f"{html.escape(label)}{'' if robot else ' (robot in its own colours; trail)'}</div>"
        for label, robot, trail in legend
    )
    return f'<b>{html.escape(title)}</b>{items}<div><span></span><span class="line"></span>desired path</div>'
