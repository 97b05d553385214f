"""Adopting a commissioning overlay on a running suite: write it, set it on every node.

The overlay (``core.commissioning.overlay``) is a params file structure
``{'/**/<node>': {'ros__parameters': {...}}}``. It is written to a YAML file (the suite loads
it with ``--params-file`` from then on) and set live on each running node of the namespace
through its parameter service, so the derived gains act at once (every writable parameter
takes effect on the node's next step). A node that refuses a value reports why; the result
of each node is logged.
"""
from __future__ import annotations

import os
from pathlib import Path

import yaml
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient


def default_path() -> Path:
    """``$ROS_HOME/segment_lift_commissioned.yaml`` (``~/.ros`` when ROS_HOME is unset)."""
    home = Path(os.environ.get('ROS_HOME', Path.home() / '.ros'))
    return home / 'segment_lift_commissioned.yaml'


def write_overlay(overlay: dict, path: str | Path) -> Path:
    path = Path(path).expanduser()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(overlay, sort_keys=False))
    return path


def adopt(node, overlay: dict, output: str | Path = '') -> str:
    """Write ``overlay`` to ``output`` ('' = :func:`default_path`) and set it on the nodes;
    the path written, or why it was not (the nodes get it either way)."""
    try:
        path = str(write_overlay(overlay, output or default_path()))
    except OSError as err:
        path = f'(not written: {err})'
    nodes = set_on_nodes(node, overlay)
    node.get_logger().info(f'commissioning overlay written to {path}, set on {nodes}')
    return path


def set_on_nodes(node, overlay: dict) -> list[str]:
    """Send every ``/**/<name>`` section to ``<namespace>/<name>``; returns the node names."""
    namespace = node.get_namespace().rstrip('/')
    sent = []
    for key, section in overlay.items():
        name = key.split('/')[-1]
        values = (section or {}).get('ros__parameters') if isinstance(section, dict) else None
        if not values or name == node.get_name() or name == 'commissioning_record':
            continue                    # the record is for the file only: no node reads it
        client = AsyncParameterClient(node, f'{namespace}/{name}')
        parameters = [Parameter(k, value=v) for k, v in values.items()]

        def done(future, target=name, client=client):
            try:
                results = future.result().results
                refused = [f'{p.name}: {r.reason}' for p, r in zip(parameters, results)
                           if not r.successful]
            except Exception as err:  # noqa: BLE001 - a missing node is reported, not raised
                refused = [repr(err)]
            if refused:
                node.get_logger().warning(f'commissioning overlay on {target}: refused '
                                          f'{refused}')
            else:
                node.get_logger().info(f'commissioning overlay set on {target}')

        client.set_parameters(parameters).add_done_callback(done)
        sent.append(name)
    return sent
