"""Shared test fixtures: an isolated ROS domain per test process group."""
from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

_domains = itertools.count()


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID unlikely to be shared with a parallel test run (0..100)."""
    base = (os.getpid() * 7) % 60
    return 1 + (base + next(_domains)) % 100


@pytest.fixture
def ros_env(monkeypatch) -> dict[str, str]:
    """Environment for node processes: own domain, localhost discovery only."""
    domain = str(fresh_domain_id())
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO), env.get('PYTHONPATH', '')])
    env['PYTHONUNBUFFERED'] = '1'
    return env
