"""Where the shipped configuration lives, for an installed (colcon/pip) or source checkout."""
from __future__ import annotations

from pathlib import Path

PACKAGE = 'segment_lift_ros'


def config_dir() -> Path:
    """Return the directory holding the shipped params and scenario YAML files.

    Order: the ament share directory of an installed package (colcon build), then the
    ``config/`` folder beside the package sources (``pip install -e .`` or a checkout).
    """
    try:
        from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
        try:
            share = Path(get_package_share_directory(PACKAGE)) / 'config'
            if share.is_dir():
                return share
        except (PackageNotFoundError, OSError, ValueError):
            pass
    except ImportError:  # pragma: no cover - ament_index ships with rclpy
        pass
    source = Path(__file__).resolve().parent.parent / 'config'
    if source.is_dir():
        return source
    raise FileNotFoundError(f'cannot find the {PACKAGE} config directory')


def params_file(name: str = 'segment_lift.yaml') -> Path:
    """Path of a shipped params file (default: the suite's node parameters)."""
    return config_dir() / name


def scenario_file(name: str) -> Path:
    """Path of a shipped scenario YAML by scenario name (``bench_loaded``) or path."""
    candidate = Path(name)
    if candidate.suffix in ('.yaml', '.yml') and candidate.is_file():
        return candidate
    path = config_dir() / 'scenarios' / f'{name}.yaml'
    if not path.is_file():
        known = sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml'))
        raise FileNotFoundError(f'unknown scenario {name!r}; known: {", ".join(known)}')
    return path
