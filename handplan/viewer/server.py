"""A meshcat server that listens where it is told (127.0.0.1 by default) and ends with its parent.

meshcat's own server (``meshcat.servers.zmqserver``) binds its web server to every interface (0.0.0.0
and ::): anyone who can reach the machine gets the page and, over its websocket, the whole scene with
the hand's meshes. This one, run as ``python -m handplan.viewer.server --host H --port P --parent PID``
by :func:`start_server`, is meshcat's bridge with

- its web server bound to ``H`` only (default 127.0.0.1) and port ``P`` (default: the first free one from
  7000), and its ZMQ socket always on 127.0.0.1 (only the local Python process talks to it);
- a watchdog: it stops as soon as its parent process is gone (however the parent ended, SIGKILL
  included), so no server is left orphaned.

:func:`start_server` also stops the server at the parent's exit (``atexit``), and the ``handplan``
command's SIGTERM/SIGHUP handling (:mod:`handplan.signals`) runs that cleanup. :func:`start_visualizer`
gives the viewer (:mod:`handplan.viewer`) a meshcat visualizer on such a server.
"""

from __future__ import annotations

import argparse
import atexit
import ipaddress
import os
import subprocess
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import IO, Any

from handplan.exceptions import HandplanError

LOCAL = "127.0.0.1"
#: How often the server checks that its parent is still there [s].
WATCH_PERIOD = 0.5


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (127.0.0.0/8, ::1, localhost)."""
    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str, port: int | None) -> str | None:
    """The warning to print when the web server listens beyond this machine, else ``None``."""
    if is_loopback(host):
        return None
    where = f"{host}:{port}" if port else host
    return (f"warning: the view is served on {where}: anyone who can reach this machine there can see the plan "
            "(the hand's meshes included) and change the view; use --host 127.0.0.1 (the default) to keep it local")


@dataclass
class Server:
    """A started server: its process, ZMQ address and web URL."""

    proc: subprocess.Popen
    zmq_url: str
    web_url: str

    def stop(self) -> None:
        """End the server (and wait for it)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _drain(stream: IO[bytes]) -> None:
    for _ in iter(stream.readline, b""):
        pass


def start_server(host: str = LOCAL, port: int | None = None) -> Server:
    """Start the server (see the module docstring) and wait until it listens.

    Raises:
        RuntimeError: If it ends before saying where it listens (a port in use, an address not of this
            machine), with its message.
    """
    args = [sys.executable, "-m", "handplan.viewer.server", "--host", host, "--parent", str(os.getpid())]
    if port is not None:
        args += ["--port", str(int(port))]
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    if not (proc.stdout is not None and proc.stderr is not None):  # both PIPE
        raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                            "(both PIPE)")
    urls: dict[str, str] = {}
    while len(urls) < 2:
        line = proc.stdout.readline().decode("utf-8", "replace").strip()
        if not line:
            if proc.poll() is not None:
                err = proc.stderr.read().decode("utf-8", "replace").strip().splitlines()
                raise RuntimeError(err[-1] if err else f"the meshcat server ended with code {proc.returncode}")
            continue
        key, _, value = line.partition("=")
        if key in ("zmq_url", "web_url"):
            urls[key] = value
    server = Server(proc, urls["zmq_url"], urls["web_url"])
    for stream in (proc.stdout, proc.stderr):  # nobody reads them from now on: keep them from filling up
        threading.Thread(target=_drain, args=(stream,), daemon=True).start()
    atexit.register(server.stop)
    return server


def start_visualizer(zmq_url: str | None = None, host: str = LOCAL, port: int | None = None) -> Any:
    """A :class:`meshcat.Visualizer` on a new server (:func:`start_server`: web server on ``host:port``,
    a warning on stderr when that is beyond this machine; it ends with this process), or on the server
    already running at ``zmq_url``. The started server's process and URL are ``vis.window.server_proc``
    and ``vis.window.web_url``.

    Raises:
        handplan.viewer.ViewerError: If the server cannot start or be reached.
    """
    import contextlib
    import io

    import meshcat

    from handplan.viewer.base import ViewerError

    server = None
    try:
        if zmq_url is None:
            server = start_server(host, port)
            zmq_url = server.zmq_url
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL: the caller says it once
            vis = meshcat.Visualizer(zmq_url=zmq_url)
    except Exception as err:  # zmq/tornado errors when the server cannot start
        if server is not None:
            server.stop()
        raise ViewerError(f"cannot start the meshcat server on {host}:{port or 7000}: {err}") from None
    if server is not None:
        vis.window.server_proc = server.proc
        vis.window.web_url = server.web_url
        warning = exposure_warning(host, int(server.web_url.rsplit(":", 1)[1].split("/")[0]))
        if warning:
            print(f"handplan: {warning}", file=sys.stderr, flush=True)
    return vis


def _serve(host: str, port: int | None, parent: int) -> None:
    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class Bridge(ZMQWebSocketBridge):
        def make_app(self) -> Any:
            app = super().make_app()
            listen = app.listen
            app.listen = lambda p, **kw: listen(p, address=host, **kw)  # the web server on host only
            return app

    bridge = Bridge(host=LOCAL, port=port)  # LOCAL: the ZMQ socket, and the host tornado would not use
    shown = f"[{host}]" if ":" in host else host
    bridge.web_url = f"http://{shown}:{bridge.fileserver_port}/static/"

    def watch() -> None:
        if os.getppid() != parent:
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(watch, WATCH_PERIOD * 1000).start()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description="meshcat's server, bound to one address, ending with its parent")
    p.add_argument("--host", default=LOCAL)
    p.add_argument("--port", type=int)
    p.add_argument("--parent", type=int, default=os.getppid())
    a = p.parse_args(argv)
    _serve(a.host, a.port, a.parent)


if __name__ == "__main__":  # pragma: no cover
    main()


__all__ = ["LOCAL", "Server", "exposure_warning", "is_loopback", "start_server", "start_visualizer"]
