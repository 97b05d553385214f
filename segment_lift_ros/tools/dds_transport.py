"""The DDS transport of a one-host suite: Fast DDS over UDP on the loopback interface.

Under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps gives every participant
Fast DDS's shared-memory transport; neither ``FASTDDS_BUILTIN_TRANSPORTS`` nor a profile
file removes it (the port segments stay mapped either way; ``test/test_dds_transport.py``).
That transport checks the health of another participant's port when it opens it and, when
the port's listeners have not answered since the previous check, sleeps a third of
``healthy_check_timeout_ms`` (333 ms) while holding a lock the writers of the process need
(eProsima/Fast-DDS#6535). A 100 Hz ``publish()`` blocked for 324-337 ms 1-4 times in six
joins of a reader, in each of 7 runs, about 3 s after a participant appeared
(``tools.bench_dds_joins``). With a bare rclpy node started every 4 s beside a real-time
lift (an operator's tool coming and going), 3 of 6 layout runs lost 320-330 ms: the
separate-process loop missed 161 valve commands and the lift FAULTed 2.8 s into its move,
the composed plant's timer lost 31 and 95 periods. Over loopback UDP no run had a gap over
20 ms.

:func:`child_env` gives what a launched process needs instead: the shipped profile
``config/fastdds_loopback_udp.xml`` (UDP on 127.0.0.1 only, discovery by unicast to
127.0.0.1 for participant ids 0-31, no multicast: the reach of LOCALHOST) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, under which rmw keeps the profile's transports.
It applies only to a LOCALHOST environment without a profile or static peers of its own: a
SUBNET run (two hosts; the cabinet's own processes keep shared memory there) or a user's
profile is left as it is. Processes so configured talk to LOCALHOST and SUBNET participants
of the same host (``test/test_dds_transport.py``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from ..paths import config_dir

LOOPBACK_UDP = 'loopback-udp'      # the launcher's default
AS_CONFIGURED = 'environment'      # the environment's transports, untouched
CHOICES = (LOOPBACK_UDP, AS_CONFIGURED)
PROFILE_NAME = 'fastdds_loopback_udp.xml'
# The variables through which Fast DDS 2.x (and 3.x) reads a default profile file.
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def profile_path() -> Path:
    """The shipped loopback-UDP profile (share/segment_lift_ros/config or the checkout)."""
    return config_dir() / PROFILE_NAME


def is_localhost(environ: Mapping[str, str]) -> bool:
    """Whether ``environ`` asks for localhost-only discovery as rcl reads it: the deprecated
    ``ROS_LOCALHOST_ONLY=1`` wins over any range, else ``ROS_AUTOMATIC_DISCOVERY_RANGE``
    LOCALHOST."""
    if environ.get('ROS_LOCALHOST_ONLY', '').strip() == '1':
        return True
    return environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper() == 'LOCALHOST'


def child_env(environ: Mapping[str, str], choice: str = LOOPBACK_UDP) -> dict[str, str]:
    """The variables to set in a child of ``environ`` for the transport ``choice``: for
    ``loopback-udp`` in a LOCALHOST environment without a profile file or static peers of
    its own (the profile would confine those to 127.0.0.1), the profile and the SUBNET range;
    otherwise nothing, also when the shipped profile is missing (an older install: SUBNET
    without it would be multicast on every interface). ValueError for an unknown choice."""
    if choice not in CHOICES:
        raise ValueError(f'DDS transport must be one of {", ".join(CHOICES)}, got {choice!r}')
    if choice == AS_CONFIGURED or not is_localhost(environ):
        return {}
    if any(environ.get(name) for name in PROFILE_VARIABLES) or environ.get('ROS_STATIC_PEERS'):
        return {}
    if not profile_path().is_file():
        return {}
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile_path()),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}


def apply(environ, choice: str = LOOPBACK_UDP):
    """``environ`` (a dict or ``os.environ``) with :func:`child_env` set in it, in place, and
    then without ``ROS_LOCALHOST_ONLY`` (deprecated; rcl warns about it beside a range);
    returned for chaining."""
    changes = child_env(environ, choice)
    if changes:
        environ.update(changes)
        environ.pop('ROS_LOCALHOST_ONLY', None)
    return environ


def drop_loopback(environ: dict[str, str]) -> dict[str, str]:
    """``environ`` without the loopback profile (in place; returned): for a process that must
    reach another host (``tools.two_hosts``), which that profile would confine to 127.0.0.1."""
    for name in PROFILE_VARIABLES:
        if Path(environ.get(name, '')).name == PROFILE_NAME:
            del environ[name]
    return environ


def describe(environ: Mapping[str, str]) -> str:
    """One line on the transport a process started with ``environ`` gets."""
    profile = next((environ[n] for n in PROFILE_VARIABLES if environ.get(n)), '')
    wanted = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') or 'unset'
    if profile and Path(profile).name == PROFILE_NAME and wanted.upper() == 'SUBNET':
        return 'DDS: UDP on loopback only (no shared memory), discovery by unicast to 127.0.0.1'
    if profile:
        return f'DDS: the profile {profile}, discovery range {wanted}'
    if is_localhost(environ):
        return 'DDS: rmw_fastrtps LOCALHOST (shared memory and UDP on loopback)'
    return f'DDS: Fast DDS defaults, discovery range {wanted}'
