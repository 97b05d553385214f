"""Static checks: pyflakes and pycodestyle rules over the package and the tests (ruff)."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def test_ruff_finds_no_errors_unused_names_or_long_lines():
    ruff = shutil.which('ruff') or str(Path(sys.executable).with_name('ruff'))
    if not Path(ruff).exists():
        pytest.fail('ruff is not installed (requirements.txt lists it)')
    result = subprocess.run([ruff, 'check', '--select', 'E,F,W', '--line-length', '110',
                             '--no-cache', 'segment_lift_ros', 'test', 'setup.py'],
                            cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_core_bag_and_name_modules_never_import_rclpy():
    importing = re.compile(r'^\s*(import rclpy|from rclpy|from \.+nodes|from segment_lift_ros'
                           r'\.nodes|from \.+ import contract)', re.MULTILINE)
    package = REPO / 'segment_lift_ros'
    modules = [p for folder in ('core', 'bagio') for p in (package / folder).rglob('*.py')]
    modules += [package / 'names.py', package / 'parameters.py']
    assert len(modules) > 25
    offenders = [str(p.relative_to(REPO)) for p in modules if importing.search(p.read_text())]
    assert offenders == []
