"""``replay.html``: a run (or compared runs) as one self-contained file that plays in any browser.

The scene of :mod:`nsmc.viewer.scene` is drawn on a meshcat Visualizer whose window records the
commands instead of sending them to a server; the file is what meshcat's ``static_html()``
makes — its viewer script inlined, then every recorded command (msgpack, gzipped, in
base64: Collada meshes shrink about fourfold), the animation last — plus a legend and a way to jump to a moment (``replay.html#t=3.5`` shows
t = 3.5 s, paused). No server, no network: nothing in the file points outside it.
"""

from __future__ import annotations

import base64
import gzip
import html
import struct
from collections.abc import Sequence
from pathlib import Path

import meshcat
import umsgpack

from nsmc.results.output import write_file
from nsmc.viewer import legend
from nsmc.viewer.scene import FPS, Scene, Track, tracks_for

_VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"


class RecordingWindow:
    """A meshcat window without a server: keeps the scene tree that a server would keep."""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command) -> None:
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()

    def commands(self) -> list[bytes]:
        """Every recorded command in tree order (as meshcat's server replays them), animations last."""
        from meshcat.servers.tree import walk

        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out += node.properties
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations


def recording_visualizer():
    """A ``meshcat.Visualizer`` drawing into a :class:`RecordingWindow`."""
    import meshcat

    return meshcat.Visualizer(window=RecordingWindow())


def page(commands: Sequence[bytes], title: str, legend_rows: Sequence[tuple[str, str, str]]) -> str:
    """The HTML page: meshcat's viewer, the commands, a legend, ``#t=SECONDS`` to seek."""
    return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
{legend.CSS}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="nsmc-legend">{legend.contents(title, legend_rows)}</div>
<script>
{_VIEWER_JS.read_text()}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
// The scene's commands: msgpack messages, each after its 4-byte length, gzipped and in
// base64. They are applied in order, the animation last (meshcat's own export fetches each
// from a data: URL, and those land in any order: a pose could overwrite the animation's).
var scene = "{base64.b64encode(gzip.compress(_framed(commands), 6, mtime=0)).decode("ascii")}";
(async function () {{
  var text = atob(scene), packed = new Uint8Array(text.length);
  for (var j = 0; j < text.length; j++) packed[j] = text.charCodeAt(j);
  scene = text = null;
  var stream = new Blob([packed]).stream().pipeThrough(new DecompressionStream("gzip"));
  var data = new Uint8Array(await new Response(stream).arrayBuffer());
  var view = new DataView(data.buffer);
  for (var at = 0; at < data.length; ) {{
    var size = view.getUint32(at, false);
    viewer.handle_command_bytearray(data.subarray(at + 4, at + 4 + size));
    at += 4 + size;
  }}
  // replay.html#t=3.5 shows that moment, paused.
  var m = /[#&]t=([0-9.]+)/.exec(window.location.hash);
  if (m) {{
    var t = parseFloat(m[1]);
    viewer.animator.pause(); viewer.animator.seek(t); viewer.animator.display_progress(t);
  }}
  document.body.setAttribute("data-nsmc-ready", "1");
}})();
</script>
</body>
</html>
"""


def _framed(commands: Sequence[bytes]) -> bytes:
    return b"".join(struct.pack(">I", len(c)) + c for c in commands)


def write_replay(path: Path, tracks: Sequence[Track], title: str, fps: float = FPS) -> tuple[Path, list[str]]:
    """Write ``replay.html`` for the tracks; returns (path, warnings of the scene)."""
    vis = recording_visualizer()
    scene = Scene(vis, tracks, fps).build()
    vis.set_animation(scene.animation(), play=True, repetitions=float("inf"))
    text = page(vis.window.commands(), title, scene.legend())
    return write_file(path, lambda tmp: tmp.write_text(text, encoding="utf-8")), scene.warnings


def write_run_replay(path: Path, runs: Sequence, experiment) -> list[str]:
    """replay.html of an experiment's runs (ghosts when several); returns the scene's warnings."""
    tracks = tracks_for([(r.label, r.result) for r in runs], [experiment.robot] * len(runs))
    return write_replay(path, tracks, experiment.name)[1]
