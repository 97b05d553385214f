"""The package installs the way ROS 2 users run it: colcon build, ``ros2 run``, pip.

A copy of the package files (never the working tree itself: builds write build/ and
egg-info beside setup.py) is built in a temporary workspace. ``ros2 run segment_lift_ros
<exe>`` needs exactly what is checked here: the ament index marker under the install
prefix, ``AMENT_PREFIX_PATH`` holding that prefix after ``source install/setup.bash``, and
an executable ``lib/segment_lift_ros/<exe>``. Node modules that other work has not written
yet do not matter: console scripts import their target only when run.
"""
from __future__ import annotations

import ast
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = 'segment_lift_ros'
PACKAGE_FILES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', PACKAGE, 'config')
# docs/design.md §2: one executable per node.
DESIGN_NODES = {'plant', 'displacement_filter', 'identifier', 'smc_controller', 'synchroniser',
                'lift_manager', 'recorder'}
RUNTIME_DEPENDENCIES = {'rclpy', 'std_msgs', 'sensor_msgs', 'trajectory_msgs', 'diagnostic_msgs',
                        'std_srvs', 'rosgraph_msgs'}
VENV_BIN = Path(sys.prefix) / 'bin'
BUILD_TIMEOUT = 300


def setup_py_dicts() -> dict[str, dict[str, str]]:
    """The module-level dict literals of setup.py (NODE_EXECUTABLES, TOOLS), by parsing."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    found = {}
    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name)
                and node.targets[0].id in ('NODE_EXECUTABLES', 'TOOLS')):
            found[node.targets[0].id] = ast.literal_eval(node.value)
    return found


def executables() -> dict[str, str]:
    dicts = setup_py_dicts()
    return {**dicts['NODE_EXECUTABLES'], **dicts['TOOLS']}


def copy_package(destination: Path) -> Path:
    destination.mkdir(parents=True)
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info')
    for name in PACKAGE_FILES:
        source = REPO / name
        if source.is_dir():
            shutil.copytree(source, destination / name, ignore=ignore)
        elif source.exists():
            shutil.copy2(source, destination / name)
    return destination


def clean_env(**extra: str) -> dict[str, str]:
    """A minimal environment: no PYTHONPATH pointing at the checkout, no ROS setup."""
    env = {'HOME': os.environ.get('HOME', '/tmp'), 'PATH': f'{VENV_BIN}:/usr/bin:/bin',
           'LANG': 'C.UTF-8'}
    env.update(extra)
    return env


def run(cmd, cwd: Path, env: dict[str, str], timeout: float = BUILD_TIMEOUT):
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, (f'{cmd} failed ({result.returncode}):\n'
                                    f'{result.stdout[-3000:]}\n{result.stderr[-3000:]}')
    return result


# --- fast checks of the package definition ---------------------------------------------------

def test_setup_py_lists_every_design_node_and_targets_define_main():
    dicts = setup_py_dicts()
    assert DESIGN_NODES <= set(dicts['NODE_EXECUTABLES'])
    assert 'segment-lift' in dicts['TOOLS']
    for name, target in executables().items():
        module, _, function = target.partition(':')
        assert module.startswith(PACKAGE + '.') and function == 'main', (name, target)
        path = REPO / (module.replace('.', '/') + '.py')
        if not path.exists():        # written by other work; the build must not need it
            continue
        tree = ast.parse(path.read_text())
        assert any(isinstance(n, ast.FunctionDef) and n.name == 'main' for n in tree.body), \
            f'{path.relative_to(REPO)} has no top-level main() for {name}'


def test_package_xml_is_valid_format3_ament_python_with_runtime_dependencies():
    catkin_pkg = pytest.importorskip('catkin_pkg.package')
    package = catkin_pkg.parse_package(str(REPO / 'package.xml'))
    package.validate()              # rejects e.g. malformed maintainer e-mail addresses
    assert package.package_format == 3
    assert package.name == PACKAGE
    assert [e.content for e in package.exports if e.tagname == 'build_type'] == ['ament_python']
    depends = {d.name for d in package.exec_depends}
    assert RUNTIME_DEPENDENCIES <= depends, RUNTIME_DEPENDENCIES - depends
    # setup.py and package.xml describe the same package; the ament marker names it.
    setup_text = (REPO / 'setup.py').read_text()
    assert f"PACKAGE = '{package.name}'" in setup_text
    assert f"version='{package.version}'" in setup_text
    assert (REPO / 'resource' / PACKAGE).is_file()


# --- colcon build -------------------------------------------------------------------------------

@pytest.fixture(scope='module', params=['copy', 'symlink'])
def colcon_ws(request, tmp_path_factory):
    """A colcon workspace with this package built (plain and --symlink-install)."""
    if not (VENV_BIN / 'colcon').exists():
        pytest.skip(f'colcon not installed in {VENV_BIN}')
    ws = tmp_path_factory.mktemp(f'colcon_{request.param}')
    copy_package(ws / 'src' / PACKAGE)
    cmd = [str(VENV_BIN / 'colcon'), 'build', '--base-paths', 'src']
    if request.param == 'symlink':
        cmd.append('--symlink-install')
    # ROS wheels in a venv: the venv prefix is the underlay (it holds share/ament_index).
    run(cmd, ws, clean_env(AMENT_PREFIX_PATH=sys.prefix, COLCON_HOME=str(ws / '.colcon')))
    return ws


@pytest.mark.slow
def test_colcon_installs_executables_index_marker_and_share_files(colcon_ws):
    prefix = colcon_ws / 'install' / PACKAGE
    for name in executables():
        exe = prefix / 'lib' / PACKAGE / name
        assert exe.is_file(), f'missing executable {exe}'
        assert exe.stat().st_mode & stat.S_IXUSR, f'{exe} is not executable'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    share = prefix / 'share' / PACKAGE
    assert (share / 'package.xml').is_file()
    source = colcon_ws / 'src' / PACKAGE       # the copy that was built
    for pattern in ('config/*.yaml', 'config/*.xml', 'config/scenarios/*.yaml'):
        shipped = sorted(p.name for p in source.glob(pattern))
        installed = sorted(p.name for p in share.glob(pattern))
        assert installed == shipped, pattern


@pytest.mark.slow
def test_colcon_installs_the_default_params_file(colcon_ws):
    if not list((colcon_ws / 'src' / PACKAGE).glob('config/*.yaml')):
        pytest.skip('config/ has no params YAML yet')
    share = colcon_ws / 'install' / PACKAGE / 'share' / PACKAGE
    assert (share / 'config' / 'segment_lift.yaml').is_file()   # paths.params_file()


@pytest.mark.slow
def test_sourced_install_runs_an_executable_and_resolves_the_share_directory(colcon_ws):
    install = colcon_ws / 'install'
    share = install / PACKAGE / 'share' / PACKAGE
    probe = ('import segment_lift_ros, importlib.metadata as md\n'
             'from ament_index_python.packages import get_package_share_directory as share\n'
             'print(share("segment_lift_ros"))\n'
             'print(segment_lift_ros.__file__)\n'
             'names = {e.name for e in md.entry_points(group="console_scripts")}\n'
             'print(" ".join(sorted(names)))\n')
    script = (f'set -e\nsource {install}/setup.bash\n'
              f'{install}/{PACKAGE}/lib/{PACKAGE}/segment-lift --help\n'
              f'echo "AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH"\n'
              f'python -c \'{probe}\'\n')
    # cwd outside the checkout and a clean environment: only the install can be found.
    result = run(['bash', '-c', script], cwd=colcon_ws, env=clean_env(), timeout=60)
    lines = result.stdout.splitlines()
    assert lines[0].startswith('usage: segment-lift')
    ament_line = next(line for line in lines if line.startswith('AMENT_PREFIX_PATH='))
    assert str(install / PACKAGE) in ament_line.split('=', 1)[1].split(':')
    share_dir, module_file, entry_points = lines[-3:]
    assert Path(share_dir).resolve() == share.resolve()
    assert Path(module_file).resolve().is_relative_to(colcon_ws.resolve())
    assert not Path(module_file).resolve().is_relative_to(REPO)
    assert set(executables()) <= set(entry_points.split())


# --- pip --------------------------------------------------------------------------------------

@pytest.mark.slow
def test_pip_editable_install_puts_the_scripts_in_the_venv_bin(tmp_path):
    source = copy_package(tmp_path / 'src' / PACKAGE)
    venv = tmp_path / 'venv'
    run([sys.executable, '-m', 'venv', '--system-site-packages', str(venv)], tmp_path,
        clean_env(), timeout=120)
    python = venv / 'bin' / 'python'
    # A fresh venv's setuptools 65 has no bdist_wheel without the ``wheel`` package, so the
    # build runs isolated (pip takes the build backend from its configured index).
    run([str(python), '-m', 'pip', 'install', '--no-deps', '--disable-pip-version-check',
         '-e', str(source)], tmp_path, clean_env())
    for name in executables():
        assert (venv / 'bin' / name).is_file(), f'{name} not in {venv / "bin"}'
    assert not (venv / 'lib' / PACKAGE).exists()   # setup.cfg install_scripts does not apply
    result = run([str(venv / 'bin' / 'segment-lift'), '--help'], tmp_path, clean_env(),
                 timeout=60)
    assert result.stdout.startswith('usage: segment-lift')
    # Editable: a module added after the install is importable without reinstalling.
    (source / PACKAGE / 'tools' / 'added_after_install.py').write_text('VALUE = 42\n')
    result = run([str(python), '-c', 'from segment_lift_ros.tools import added_after_install '
                  'as m; print(m.VALUE, m.__file__)'], tmp_path, clean_env(), timeout=60)
    value, module_file = result.stdout.split()
    assert value == '42' and Path(module_file).resolve().is_relative_to(source.resolve())
