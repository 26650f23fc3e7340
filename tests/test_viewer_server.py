"""The view's server: bound to 127.0.0.1 unless told otherwise, and never left running.

Each test starts a real ``handplan view PLAN --no-browser`` process, waits for the URL it prints, reads
the listening sockets of its meshcat server with psutil, connects from this machine's other addresses,
then ends the command with a real signal and checks that the server is gone.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil", reason="psutil reads the server's sockets")
pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    from handplan.scenario import build_planner, load_scenario

    path = tmp_path_factory.mktemp("plan") / "plan.npz"
    build_planner(load_scenario(overrides={"planner.steps": 3})[0]).run(out=path)
    return path


def start_view(plan: Path, *extra: str):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "handplan", "view", str(plan), "--no-browser", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    for line in proc.stdout:
        if " at http" in line:
            url = line.rsplit(" at ", 1)[1].strip()
            break
    else:
        raise AssertionError(proc.stderr.read())
    (server,) = psutil.Process(proc.pid).children(recursive=True)
    listening = [c.laddr for c in server.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN]
    return proc, server, url, listening


def other_addresses() -> list[str]:
    """This machine's IPv4 addresses that are not loopback."""
    out = []
    for addrs in psutil.net_if_addrs().values():
        for a in addrs:
            if a.family == socket.AF_INET and not a.address.startswith("127."):
                out.append(a.address)
    return out


def stop(proc, server, sig=signal.SIGTERM) -> int:
    proc.send_signal(sig)
    proc.wait(timeout=60)
    _, alive = psutil.wait_procs([server], timeout=10)
    assert not alive, "the meshcat server was left running"
    return proc.returncode


def test_the_view_listens_on_loopback_only(plan):
    proc, server, url, listening = start_view(plan)
    try:
        assert url.startswith("http://127.0.0.1:")
        assert len(listening) == 2 and all(a.ip == "127.0.0.1" for a in listening), listening  # web and ZMQ
        web = int(url.rsplit(":", 1)[1].split("/")[0])
        for address in other_addresses():
            with socket.socket() as s:
                s.settimeout(5)
                assert s.connect_ex((address, web)) != 0, f"the view answers on {address}"
        with socket.create_connection(("127.0.0.1", web), timeout=5):
            pass
    finally:
        assert stop(proc, server) == 143


def test_another_host_is_served_with_a_warning(plan):
    proc, server, url, listening = start_view(plan, "--host", "0.0.0.0", "--port", "0")
    try:
        web = [a for a in listening if a.ip == "0.0.0.0"]
        assert len(web) == 1 and web[0].port > 0
        assert [a.ip for a in listening if a not in web] == ["127.0.0.1"]  # ZMQ stays local
    finally:
        stop(proc, server)
    assert "warning: the view is served on 0.0.0.0" in proc.stderr.read()


# SIGINT in the fast pass; the other signals (2-4 s each) in CI's slow pass
@pytest.mark.parametrize("sig, code", [pytest.param(signal.SIGTERM, 143, marks=pytest.mark.slow),
                                       pytest.param(signal.SIGHUP, 129, marks=pytest.mark.slow), (signal.SIGINT, 0),
                                       pytest.param(signal.SIGKILL, -9, marks=pytest.mark.slow)],
                         ids=["SIGTERM", "SIGHUP", "SIGINT", "SIGKILL"])
def test_no_server_is_left_running(plan, sig, code):
    proc, server, _, _ = start_view(plan)
    assert stop(proc, server, sig) == code
