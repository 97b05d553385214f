"""Two computers on one machine: a control cabinet and an operator station as two network
namespaces joined by a veth pair, for the two-host test and ``segment-lift bench``.

Each namespace has only its loopback and its end of the veth (``10.231.<n>.1`` cabinet,
``.2`` station, a /24 of its own), so DDS discovery and data can only cross that link and
``ip link set ... down`` cuts it like a pulled cable. DDS set-up per host (:meth:`env`):
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (multicast on the link) plus the other host as
``ROS_STATIC_PEERS`` (unicast discovery, so a link that comes back needs no multicast
route); the station speaks UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): namespaces share
``/dev/shm``, and Fast DDS would otherwise hand cabinet data to the station through shared
memory, around the link. On two real computers nothing of that is needed beyond the
discovery range and peers (README, "Deploying on two hosts").

Needs root (``ip netns``); :func:`unavailable` says why not otherwise. Everything made is
named after the creating process (``sl<pid>c``, ``sl<pid>s``) and removed by :meth:`close`,
which also ends every process still inside the two namespaces (only this object's ones).
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from ..nodes._realtime import start_ordinary
from . import dds_transport

HOSTS = ('cabinet', 'station')


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check,
                          timeout=20)


def unavailable() -> str | None:
    """Why two namespaces cannot be made here (None when they can)."""
    if os.geteuid() != 0:
        return 'not root: ip netns needs CAP_SYS_ADMIN'
    probe = f'slprobe{os.getpid()}'
    try:
        made = _ip('netns', 'add', probe, check=False)
    except (OSError, subprocess.SubprocessError) as err:
        return f'ip netns not usable: {err}'
    if made.returncode != 0:
        return f'ip netns add refused: {made.stderr.strip()}'
    _ip('netns', 'del', probe, check=False)
    return None


class TwoHosts:
    """The two namespaces and the link; a context manager (``close`` on exit)."""

    def __init__(self, domain_id: int, tag: str | None = None) -> None:
        tag = tag or str(os.getpid())
        self.tag = tag
        self.domain_id = int(domain_id)
        self.ns = {'cabinet': f'sl{tag}c', 'station': f'sl{tag}s'}
        self.dev = {'cabinet': f'sl{tag}c0', 'station': f'sl{tag}s0'}
        octet = int(tag) % 250 + 1 if tag.isdigit() else 1
        self.addr = {'cabinet': f'10.231.{octet}.1', 'station': f'10.231.{octet}.2'}
        self.processes: list[subprocess.Popen] = []
        self._made: list[str] = []

    def __enter__(self) -> 'TwoHosts':
        self.up()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def up(self) -> None:
        for host in HOSTS:
            _ip('netns', 'add', self.ns[host])
            self._made.append(self.ns[host])
        _ip('link', 'add', self.dev['cabinet'], 'type', 'veth', 'peer', 'name',
            self.dev['station'])
        for host in HOSTS:
            ns, dev = self.ns[host], self.dev[host]
            _ip('link', 'set', dev, 'netns', ns)
            _ip('-n', ns, 'addr', 'add', f'{self.addr[host]}/24', 'dev', dev)
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
        self.set_link(True)

    def set_link(self, up: bool) -> None:
        """Plug (True) or pull (False) the cable: both ends up/down, routes restored."""
        for host in HOSTS:
            ns, dev = self.ns[host], self.dev[host]
            _ip('-n', ns, 'link', 'set', dev, 'up' if up else 'down')
            if up:          # a link going down takes its multicast route with it
                _ip('-n', ns, 'route', 'replace', '224.0.0.0/4', 'dev', dev)

    def peer(self, host: str) -> str:
        return self.addr[HOSTS[1 - HOSTS.index(host)]]

    def env(self, host: str, base: dict | None = None) -> dict[str, str]:
        """Environment of a process on ``host``: DDS limited to the link."""
        env = dds_transport.drop_loopback(dict(os.environ if base is None else base))
        env.update(ROS_DOMAIN_ID=str(self.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET',
                   ROS_STATIC_PEERS=self.peer(host), PYTHONUNBUFFERED='1')
        env.pop('ROS_LOCALHOST_ONLY', None)
        if host == 'station':
            env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
        else:
            env.pop('FASTDDS_BUILTIN_TRANSPORTS', None)
        return env

    def command(self, host: str, argv: list[str]) -> list[str]:
        return ['ip', 'netns', 'exec', self.ns[host], *argv]

    def spawn(self, host: str, argv: list[str], log: Path, env: dict | None = None,
              **kwargs) -> subprocess.Popen:
        """Start ``argv`` on ``host`` (own session, output to ``log``)."""
        out = open(log, 'w')
        proc = start_ordinary(            # a node sets its own real time (SEGMENT_LIFT_RT)
            lambda: subprocess.Popen(self.command(host, argv), stdout=out,
                                     stderr=subprocess.STDOUT, env=self.env(host, env),
                                     start_new_session=True, **kwargs))
        self.processes.append(proc)
        return proc

    @staticmethod
    def stop(proc: subprocess.Popen, timeout: float = 15.0) -> int | None:
        """SIGINT the process group of ``proc`` (a launcher stops its suite), then SIGKILL."""
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(timeout)
            except ProcessLookupError:
                pass
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5.0)
        return proc.returncode

    def close(self) -> None:
        """End every process left in the namespaces, then remove them (and the veth)."""
        for proc in self.processes:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + 10.0
        for proc in self.processes:
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for ns in self._made:
            for pid in self.pids_of(ns):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        for proc in self.processes:
            if proc.poll() is None:
                proc.wait(5.0)
        for ns in self._made:
            _ip('netns', 'del', ns, check=False)
        self._made.clear()

    @staticmethod
    def pids_of(ns: str) -> list[int]:
        found = _ip('netns', 'pids', ns, check=False)
        return [int(p) for p in found.stdout.split()] if found.returncode == 0 else []


def wait_for_line(log: Path, text: str, timeout: float, proc: subprocess.Popen | None = None
                  ) -> str:
    """The first line of ``log`` containing ``text`` (RuntimeError with the log's tail after
    ``timeout`` s or when ``proc`` exits first)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        content = log.read_text(errors='replace') if log.exists() else ''
        for line in content.splitlines():
            if text in line:
                return line
        if proc is not None and proc.poll() is not None:
            break
        time.sleep(0.1)
    tail = '\n'.join((log.read_text(errors='replace') if log.exists() else '').splitlines()[-30:])
    raise RuntimeError(f'{text!r} not seen in {log} within {timeout:.0f} s:\n{tail}')
