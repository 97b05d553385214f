"""Scenario files: a plant/node configuration plus an orchestrator script (config/scenarios).

A scenario YAML holds ``name``, ``description``, ``duration`` (s of simulated time),
``params`` (per node name, merged over the shipped params file) and ``script``: a list of
``{at: <sim s>, action: enable|move|stop|estop|reset|end, ...}`` steps. Actions are scheduled
at absolute simulated times, so a lockstep run is deterministic for a seed.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..core.script import ACTIONS
from ..paths import params_file, scenario_file



@dataclass
class Scenario:
    name: str
    description: str
    duration: float
    params: dict[str, dict[str, Any]]
    script: list[dict[str, Any]]
    path: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def load_scenario(name_or_path: str) -> Scenario:
    path = scenario_file(name_or_path)
    data = yaml.safe_load(path.read_text()) or {}
    script = sorted(data.get('script', []), key=lambda step: float(step['at']))
    for step in script:
        if step.get('action') not in ACTIONS:
            raise ValueError(f'{path}: unknown action {step.get("action")!r} (known: {ACTIONS})')
    duration = float(data.get('duration', max([float(s['at']) for s in script] or [10.0])))
    known = {'name', 'description', 'duration', 'params', 'script'}
    return Scenario(name=str(data.get('name', path.stem)), description=str(data.get('description', '')),
                    duration=duration, params=data.get('params', {}) or {}, script=script, path=path,
                    extra={k: v for k, v in data.items() if k not in known})


def _deep_merge(base: dict, override: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in (override or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def run_params(scenario: Scenario, overrides: dict[str, dict[str, Any]] | None = None,
               base: Path | None = None) -> dict[str, Any]:
    """The params-file content of a run: shipped params ∘ scenario params ∘ overrides.

    ``overrides`` and the scenario's ``params`` are keyed by node name (``plant``,
    ``smc_left`` …); the special key ``all_controllers`` applies to smc_left, smc_right and
    the synchroniser alike (e.g. the method).
    """
    content = yaml.safe_load((base or params_file()).read_text()) or {}
    for layer in (scenario.params, overrides or {}):
        layer = dict(layer)
        shared = layer.pop('all_controllers', None)
        if shared:
            for node in ('smc_left', 'smc_right', 'synchroniser'):
                layer[node] = _deep_merge(layer.get(node, {}), shared)
        for node, values in layer.items():
            key = f'/**/{node}'
            section = content.setdefault(key, {'ros__parameters': {}})
            section['ros__parameters'] = _deep_merge(section.get('ros__parameters') or {},
                                                     values or {})
    plant = content.setdefault('/**/plant', {'ros__parameters': {}})['ros__parameters']
    plant.setdefault('end_time', scenario.duration)
    if not plant.get('end_time'):
        plant['end_time'] = scenario.duration
    return content


def node_params(content: dict[str, Any], node: str) -> dict[str, Any]:
    return (content.get(f'/**/{node}') or {}).get('ros__parameters', {}) or {}


def method_overlay(method: str, config_dir: str | Path | None = None
                   ) -> dict[str, dict[str, Any]]:
    """Params overlay selecting a control method with its tuned gains.

    ``<config_dir>/tuned/<method>.yaml`` (default: the shipped config; written by
    ``segment-lift tune``) holds per-node sections (``smc_left``, ``smc_right``,
    ``synchroniser``); without it only the method switches.
    """
    from ..core.methods import METHODS
    from ..paths import config_dir as shipped
    if method not in METHODS:
        raise ValueError(f'unknown method {method!r}; known: {METHODS}')
    overlay: dict[str, dict[str, Any]] = {'all_controllers': {'method': method}}
    tuned = Path(config_dir if config_dir is not None else shipped()) / 'tuned' / f'{method}.yaml'
    if tuned.is_file():
        data = yaml.safe_load(tuned.read_text()) or {}
        for node, values in (data.get('params') or {}).items():
            overlay[node] = _deep_merge(overlay.get(node, {}), values or {})
    return overlay


def merge_overlays(*overlays: dict[str, dict[str, Any]] | None) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for overlay in overlays:
        for node, values in (overlay or {}).items():
            out[node] = _deep_merge(out.get(node, {}), values or {})
    return out
