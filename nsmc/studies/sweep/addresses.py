"""The network addresses ``nsmc sweep`` takes: checked before Dask sees them.

Dask hangs, or answers with a traceback, on a malformed address or on a port where something
that is not a scheduler listens; the dashboard would bind every interface for ``0.0.0.0``.
So: ``--scheduler`` must be ``tcp://HOST:PORT`` (or ``HOST:PORT``) with a port from 1 to
65535, and something there must answer a Dask handshake within a few seconds; ``--dashboard``
must be ``HOST:PORT`` on a loopback address unless ``--dashboard-public`` says otherwise.
"""

from __future__ import annotations

import ipaddress
import socket

from nsmc.errors import NsmcError

#: Seconds to wait for a scheduler's first bytes (Dask's server speaks first on connect).
HANDSHAKE_SECONDS = 5.0


def split_address(text: str, option: str) -> tuple[str, int]:
    """(host, port) of ``[tcp://]HOST:PORT``; NsmcError naming the option otherwise."""
    rest = text[len("tcp://") :] if text.startswith("tcp://") else text
    if "://" in rest:
        raise NsmcError(f"{option} {text!r}: only tcp://HOST:PORT is supported")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise NsmcError(f"{option} {text!r}: expected HOST:PORT with a port from 0 to 65535")
    return host, int(port)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_dashboard(text: str, public: bool) -> str:
    """The dashboard address to bind: loopback only unless ``public``."""
    host, port = split_address(text, "--dashboard")
    if not public and not _is_loopback(host):
        raise NsmcError(
            f"--dashboard {text!r}: {host} is not a loopback address, so anyone on the network could reach the dashboard;"
            " add --dashboard-public if you mean it"
        )
    return f"{host}:{port}"


def check_scheduler(text: str) -> None:
    """Refuse a scheduler address that is malformed, unreachable, or where no Dask server speaks."""
    host, port = split_address(text, "--scheduler")
    if port == 0:
        raise NsmcError(f"--scheduler {text!r}: port 0 is not a scheduler's port")
    try:
        with socket.create_connection((host, port), timeout=HANDSHAKE_SECONDS) as conn:
            conn.settimeout(HANDSHAKE_SECONDS)
            first = conn.recv(8)
    except TimeoutError:
        raise NsmcError(
            f"--scheduler {text!r}: something listens there but says nothing in {HANDSHAKE_SECONDS:g} s; not a Dask scheduler"
        ) from None
    except OSError as exc:
        raise NsmcError(f"cannot reach the Dask scheduler at {text} ({exc.strerror or exc})") from None
    if not first:
        raise NsmcError(f"--scheduler {text!r}: the connection was closed at once; not a Dask scheduler")


def bound_link(link: str, dashboard: str) -> str:
    """The dashboard's URL with the host it is bound to (Dask's own link says 127.0.0.1 even
    for 0.0.0.0) and the port it took (the asked one may have been busy)."""
    from urllib.parse import urlsplit

    parts = urlsplit(link)
    host = dashboard.rpartition(":")[0]
    host = f"[{host}]" if ":" in host else host
    return f"{parts.scheme or 'http'}://{host}:{parts.port}{parts.path}"
