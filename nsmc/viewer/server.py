"""The meshcat server behind ``nsmc view`` and ``nsmc run --view``: loopback only, never left behind.

meshcat's own launcher (``meshcat.Visualizer()``) binds its web server on every interface
(tornado's ``listen`` without an address) and keeps running when its parent is killed. This
module starts the same server (meshcat's ZMQ-to-websocket bridge and its static page) as a
child process that

- binds 127.0.0.1 only, both the ZMQ socket (from port 6000) and the web server (from 7000);
- takes the next free port when one is busy, and says which it took;
- exits by itself when its parent process disappears (even on ``kill -9`` of the parent);
- is stopped by :class:`MeshcatServer` when its ``with`` block ends, Ctrl-C and exceptions
  included.

``python -m nsmc.viewer.server`` is the child's entry point.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from nsmc.errors import ViewerError
from nsmc.results.output import write_file
from nsmc.viewer import legend

HOST = "127.0.0.1"
ZMQ_PORT = 6000
WEB_PORT = 7000
#: How long the child may take to bind its sockets and print its URLs [s].
START_TIMEOUT = 30.0


class MeshcatServer:
    """A meshcat server child process bound to 127.0.0.1, stopped when the ``with`` block ends.

    Attributes (after start): ``pid``, ``zmq_url``, ``web_url``, ``web_port``.
    """

    def __init__(self, web_port: int = WEB_PORT, zmq_port: int = ZMQ_PORT) -> None:
        self.requested_port = web_port
        self.zmq_port = zmq_port
        self.proc: subprocess.Popen | None = None
        self.zmq_url = ""
        self.web_url = ""
        self.web_port = 0
        self._log: tempfile.TemporaryDirectory[str] | None = None

    @property
    def pid(self) -> int:
        return self.proc.pid if self.proc else 0

    def start(self) -> MeshcatServer:
        # -P: the working folder is not on the server's import path (a json.py or zmq.py there would run)
        args = [sys.executable, "-u", "-P", "-m", "nsmc.viewer.server", "--web-port", str(self.requested_port)]
        # stderr to a file: the server writes a line per browser connection (read by
        # ``browsers``); a pipe nobody reads would fill up and block it.
        self._log = tempfile.TemporaryDirectory(prefix="nsmc-meshcat-")
        log = Path(self._log.name) / "server.log"
        self.legend_file = Path(self._log.name) / "legend.html"
        args += ["--zmq-port", str(self.zmq_port), "--parent", str(os.getpid()), "--legend-file", str(self.legend_file)]
        # A session of its own: Ctrl-C in the terminal reaches nsmc only, which then stops
        # the server in order (``stop``) instead of both dying at once.
        with open(log, "ab") as stderr:
            self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=stderr, start_new_session=True)
        try:
            lines = _read_lines(self.proc, 2, START_TIMEOUT)
        except BaseException:
            self.stop()
            raise
        if len(lines) < 2 or not lines[0].startswith("zmq_url=") or not lines[1].startswith("web_url="):
            detail = self._stderr_tail()
            self.stop()
            raise ViewerError(f"the meshcat server did not start{': ' + detail if detail else ''}")
        self.zmq_url = lines[0].split("=", 1)[1]
        self.web_url = lines[1].split("=", 1)[1]
        self.web_port = int(self.web_url.rsplit(":", 1)[1].split("/")[0])
        return self

    def visualizer(self):
        """A ``meshcat.Visualizer`` connected to this server (meshcat's own URL banner muted)."""
        import meshcat

        with contextlib.redirect_stdout(io.StringIO()):
            return meshcat.Visualizer(zmq_url=self.zmq_url)

    def show_legend(self, title: str, rows) -> None:
        """Put the legend (``Scene.legend()``'s rows) on the viewer page; an open page picks it
        up within half a second."""
        text = legend.contents(title, rows)
        write_file(self.legend_file, lambda tmp: tmp.write_text(text, encoding="utf-8"))

    def announce(self) -> str:
        """The lines to print: the URL, and the port taken when the asked one was busy."""
        lines = []
        if self.web_port != self.requested_port:
            lines.append(f"port {self.requested_port} is busy; the viewer took port {self.web_port}")
        lines.append(f"viewer: {self.web_url}  (meshcat server pid {self.pid}, 127.0.0.1 only)")
        return "\n".join(lines)

    def stop(self) -> None:
        """Terminate the child (then kill it if it lingers) and reap it."""
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc is not None and proc.stdout:
            proc.stdout.close()
        if self._log is not None:
            self._log.cleanup()
            self._log = None

    def _log_text(self) -> str:
        if self._log is None:
            return ""
        return (Path(self._log.name) / "server.log").read_bytes().decode("utf-8", "replace")

    def _stderr_tail(self) -> str:
        text = self._log_text().strip().splitlines()
        return text[-1] if text else ""

    def browsers(self) -> int:
        """How many browser pages are connected now (from the server's log of websockets)."""
        text = self._log_text()
        return text.count("opened: ") - text.count("closed: ")

    def wait_for_browser(self, poll: float = 0.1) -> None:
        """Block until a browser page is connected (Ctrl-C stops waiting).

        Not meshcat's ``Visualizer.wait``: after it the server answers no further command.
        """
        while self.browsers() < 1:
            if self.proc is None or self.proc.poll() is not None:
                raise ViewerError("the meshcat server exited while waiting for a browser")
            time.sleep(poll)

    def __enter__(self) -> MeshcatServer:
        return self if self.proc else self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _read_lines(proc: subprocess.Popen, count: int, timeout: float) -> list[str]:
    """Up to ``count`` lines of the child's stdout, waiting at most ``timeout`` seconds."""
    # os.read, not readline: a buffered readline may swallow the next line too, and the
    # selector would then wait for bytes that already arrived.
    buffer = b""
    if proc.stdout is None:
        raise ValueError("_read_lines needs a child started with stdout=subprocess.PIPE")
    fd = proc.stdout.fileno()
    deadline = time.monotonic() + timeout
    with selectors.DefaultSelector() as sel:
        sel.register(fd, selectors.EVENT_READ)
        while buffer.count(b"\n") < count and time.monotonic() < deadline:
            if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
                break
            chunk = os.read(fd, 4096)
            if not chunk:  # the child exited
                break
            buffer += chunk
    return [line.decode("utf-8", "replace").strip() for line in buffer.splitlines()[:count]]


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Within the block SIGTERM raises KeyboardInterrupt, so ``finally`` and ``with`` clean up."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# --- the child process ---------------------------------------------------------------------


#: Injected into meshcat's page: load the legend once nsmc has written it (polling, since
#: a browser may open the page before the scene is built).
_LEGEND_LOADER = """<div id="nsmc-legend" hidden></div>
<script>
(function poll() {
  fetch("nsmc-legend.html", {cache: "no-store"})
    .then(function (r) { if (!r.ok) throw r.status; return r.text(); })
    .then(function (text) { var box = document.getElementById("nsmc-legend"); box.innerHTML = text; box.hidden = false; })
    .catch(function () { setTimeout(poll, 500); });
})();
</script>
"""


def _serve(web_port: int, zmq_port: int, parent: int, legend_file: Path | None = None) -> None:
    import tornado.ioloop
    import tornado.web
    from meshcat.servers import zmqserver
    from tornado.routing import PathMatches, Rule

    class ViewerPage(tornado.web.RequestHandler):
        """meshcat's index.html with the legend's box and loader added."""

        def get(self):
            page = (Path(zmqserver.VIEWER_ROOT) / zmqserver.VIEWER_HTML).read_text()
            extra = f"<style>{legend.CSS}</style>\n{_LEGEND_LOADER}" if legend_file else ""
            self.set_header("Cache-Control", "no-store")
            self.write(page.replace("</body>", extra + "</body>", 1))

    class LegendFragment(tornado.web.RequestHandler):
        def get(self):
            if legend_file is None or not legend_file.is_file():
                raise tornado.web.HTTPError(404)  # not built yet: the page asks again
            self.set_header("Cache-Control", "no-store")
            self.write(legend_file.read_text(encoding="utf-8"))

    class LoopbackBridge(zmqserver.ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            # before meshcat's own routes (static files, the websocket): the first match wins
            ours = [(r"/static/(?:index\.html)?", ViewerPage), (r"/static/nsmc-legend\.html", LegendFragment)]
            router = app.wildcard_router
            router.rules[:0] = [router.process_rule(Rule(PathMatches(path), handler)) for path, handler in ours]
            listen = app.listen
            app.listen = lambda port, **kwargs: listen(port, address=HOST, **kwargs)
            return app

    # meshcat looks these up when it searches for free ports (next one when busy).
    zmqserver.DEFAULT_ZMQ_PORT = zmq_port
    zmqserver.DEFAULT_FILESERVER_PORT = web_port
    with contextlib.redirect_stdout(sys.stderr):  # its "port in use" notes go to the log
        bridge = LoopbackBridge(host=HOST)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")

    def orphaned() -> None:
        if os.getppid() != parent:  # re-parented: nsmc is gone, so is our purpose
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(orphaned, 500).start()
    signal.signal(signal.SIGTERM, lambda *a: tornado.ioloop.IOLoop.current().add_callback_from_signal(bridge.ioloop.stop))
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m nsmc.viewer.server", description=__doc__.splitlines()[0])
    parser.add_argument("--web-port", type=int, default=WEB_PORT)
    parser.add_argument("--zmq-port", type=int, default=ZMQ_PORT)
    parser.add_argument("--parent", type=int, default=os.getppid(), help="exit when this process is gone")
    parser.add_argument("--legend-file", type=Path, help="HTML of the legend, once written (MeshcatServer.show_legend)")
    args = parser.parse_args(argv)
    _serve(args.web_port, args.zmq_port, args.parent, args.legend_file)


if __name__ == "__main__":
    main()
