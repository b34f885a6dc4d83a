"""Everything a local `hilma run` and `hilma ui` start listens on loopback only (Ray runs without auth), and
`hilma ui` takes its MLflow server down with it."""

from __future__ import annotations

import ipaddress
import os
import signal
import socket
import subprocess
import sys
import time

import psutil
import pytest

from conftest import ROOT, SPECS

# Ray components whose listeners Ray 2.61 cannot bind to loopback, by process name. None: with a loopback node
# IP every one of them binds 127.0.0.1 (see _loopback_ray in hilma/run/scheduler.py). A component that has to be
# let through here needs its note in README.md's "Security" section.
DOCUMENTED_EXCEPTIONS: frozenset[str] = frozenset()


def _is_loopback(ip: str) -> bool:
    addr = ipaddress.ip_address(ip.split("%")[0])
    # gRPC's IPv6 socket bound to ::ffff:127.0.0.1 takes IPv4 loopback connections only.
    mapped = getattr(addr, "ipv4_mapped", None)
    return (mapped or addr).is_loopback


def _listeners(root: psutil.Process) -> set[tuple[str, str, int, str]]:
    """(process name, ip, port, tcp|udp) of every socket the process tree of `root` listens on."""
    try:
        procs = [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return set()
    out = set()
    for p in procs:
        try:
            name = p.name()
            conns = p.net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            continue
        for c in conns:
            if c.type == socket.SOCK_STREAM and c.status == psutil.CONN_LISTEN:
                out.add((name, c.laddr.ip, c.laddr.port, "tcp"))
            elif c.type == socket.SOCK_DGRAM and not c.raddr:  # a bound UDP socket takes datagrams from anyone
                out.add((name, c.laddr.ip, c.laddr.port, "udp"))
    return out


def _exposed(seen):
    return sorted(s for s in seen if not _is_loopback(s[1]) and s[0] not in DOCUMENTED_EXCEPTIONS)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1)
        return s.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.slow  # run by .ci/run after the default tests
def test_local_run_listens_on_loopback_only(tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)  # hilma sets it itself
    log = tmp_path / "run.log"  # a file, not a pipe: nobody reads a pipe while the loop below polls
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "hilma", "run", str(SPECS / "stand.yaml"), "--smoke",
                                 "--artifacts", str(tmp_path / "art")], cwd=ROOT, env=env, stdout=f,
                                stderr=subprocess.STDOUT, start_new_session=True)
    root = psutil.Process(proc.pid)
    seen: set = set()
    try:
        deadline = time.time() + 300
        while proc.poll() is None and time.time() < deadline:  # listeners come and go: keep every one seen
            seen |= _listeners(root)
            time.sleep(0.2)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=60)
    assert proc.returncode == 0, log.read_text()[-3000:]
    names = {s[0] for s in seen}
    assert {"gcs_server", "raylet"} <= names, f"Ray's listeners were not seen: {sorted(seen)}"
    assert not _exposed(seen), f"listening beyond loopback: {_exposed(seen)}\nall: {sorted(seen)}"


@pytest.mark.slow  # run by .ci/run after the default tests
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT],
                         ids=["SIGTERM", "SIGINT"])
def test_ui_binds_loopback_and_a_signal_stops_the_mlflow_server(tmp_path, sig):
    import urllib.request

    port = _free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    # The signal goes to `hilma ui` alone, as from `kill PID` or a process manager (SIGINT: as Ctrl-C does, now
    # that the server is off the terminal; not ignored, as it is for a background job of a shell script).
    proc = subprocess.Popen([sys.executable, "-m", "hilma", "ui", "--artifacts", str(tmp_path / "art"),
                             "--port", str(port)], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                                        signal.SIG_DFL))
    root = psutil.Process(proc.pid)
    children: list[psutil.Process] = []
    try:
        deadline = time.time() + 180
        while time.time() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                time.sleep(0.5)
        else:
            raise AssertionError(f"the MLflow UI did not come up: {proc.poll()}")
        children = root.children(recursive=True)
        seen = _listeners(root)
        assert any(s[2] == port for s in seen), sorted(seen)
        assert not _exposed(seen), f"listening beyond loopback: {_exposed(seen)}"
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == 128 + sig
        _, alive = psutil.wait_procs(children, timeout=30)
        assert not alive, f"left running after {sig.name}: {[(p.pid, p.name()) for p in alive]}"
        assert not _port_open(port), f"port {port} still taken after {sig.name}"
    finally:
        for p in [root, *children]:
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
