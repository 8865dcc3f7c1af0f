"""The package installs like a ROS 2 ament_python package: `colcon build`, then `ros2 run`.

`ros2 run PKG EXE` finds the package prefix through the ament index
(``share/ament_index/resource_index/packages/PKG``) and runs ``<prefix>/lib/PKG/EXE``. This test
builds the package with colcon into a temporary workspace and checks exactly that lookup.
"""
from __future__ import annotations

import ast
import importlib.util
import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = 'auv_planner_ros'


def console_scripts() -> list[str]:
    """Executable names setup.py declares: its literal ones (parsed, not imported: setup.py runs
    setup()) and one per planner node of the registry, which it reads the same way."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and ' = ' in node.value \
                and ':' in node.value:
            names.append(node.value.split(' = ')[0].strip())
    spec = importlib.util.spec_from_file_location(
        '_registry', REPO / PKG / 'core' / 'planners' / 'registry.py')
    registry = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(registry)
    return [n for n in names if n and not n.startswith('_')] + [
        e.executable for e in registry.REGISTRY]


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists() and shutil.which('colcon') is None:
        pytest.skip('colcon is not installed (make setup installs colcon-common-extensions)')
    ws = tmp_path_factory.mktemp('colcon_ws')
    cmd = [str(colcon if colcon.exists() else shutil.which('colcon')), '--log-base',
           str(ws / 'log'), 'build', '--paths', str(REPO), '--build-base', str(ws / 'build'),
           '--install-base', str(ws / 'install')]
    proc = subprocess.run(cmd, cwd=ws, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / 'install' / PKG


def test_every_console_script_is_installed_where_ros2_run_looks(workspace: Path) -> None:
    names = console_scripts()
    assert {'hybrid_planner', 'astar_planner', 'map_publisher', 'recorder', 'replay',
            'demo', 'auv-planner'} <= set(names)
    assert len([n for n in names if n.endswith('_planner')]) == 15
    for name in names:
        exe = workspace / 'lib' / PKG / name
        assert exe.is_file(), f'{exe} missing'
        assert os.access(exe, os.X_OK), f'{exe} not executable'


def test_ament_index_resolves_the_prefix(workspace: Path) -> None:
    marker = workspace / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG
    assert marker.is_file()
    code = ('from ament_index_python.packages import get_package_prefix, '
            'get_package_share_directory\n'
            f'print(get_package_prefix({PKG!r}))\n'
            f'print(get_package_share_directory({PKG!r}))\n')
    env = dict(os.environ, AMENT_PREFIX_PATH=str(workspace))
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert Path(out[0]) == workspace
    share = Path(out[1])
    assert (share / 'package.xml').is_file()
    assert any((share / 'config').glob('*.yaml')), 'config/*.yaml not installed to share/'
    assert any((share / 'msg_docs').glob('*.md')), 'msg_docs/ not installed to share/'


def test_installed_cli_runs_from_the_install_space(workspace: Path) -> None:
    site = next((workspace / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site), AMENT_PREFIX_PATH=str(workspace))
    exe = workspace / 'lib' / PKG / 'auv-planner'
    proc = subprocess.run([str(exe), '--help'], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'auv-planner' in proc.stdout
    # The development venv also holds an editable install whose import hook shadows
    # PYTHONPATH; without it, the install space alone must provide the package and its data.
    code = ('import sys\n'
            'sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f)]\n'
            f'import {PKG}, {PKG}.cli, {PKG}.core.planners\n'
            f'print({PKG}.__file__)\n')
    where = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                           text=True, timeout=300, cwd=workspace)
    assert where.returncode == 0, where.stderr
    assert str(site) in where.stdout, 'the installed copy, not the source tree, was imported'


def test_installed_planner_node_answers_like_the_console_script(
        workspace: Path, tmp_path: Path, ros_domain: int) -> None:
    """``ros2 run auv_planner_ros astar_planner`` = the installed executable: it must come up,
    take a map and a goal, and publish a plan that reaches the goal."""
    sys.path.insert(0, str(Path(__file__).parent))
    from node_harness import obstacle_terrain, plan_points, Probe
    from auv_planner_ros.core.metrics import evaluate_path
    from auv_planner_ros.ros.launch import ChildProcess

    site = next((workspace / 'lib').glob('python3*/site-packages'))
    node = ChildProcess('astar_planner', {'start': [3.0, 3.0], 'time_scale': 8.0,
                                          'max_surge': 2.0},
                        domain_id=ros_domain, log=tmp_path / 'astar_planner.log',
                        command=[str(workspace / 'lib' / PKG / 'astar_planner')],
                        env={'PYTHONPATH': str(site), 'AMENT_PREFIX_PATH': str(workspace)})
    probe = None
    try:
        probe = Probe(ros_domain, 'astar_planner')
        # generous deadlines: a loaded machine starts an interpreter with numba slowly
        assert probe.wait_for_target(180.0), node.output()
        terrain = obstacle_terrain()
        probe.publish_map(terrain)
        assert probe.wait_status(lambda s: s.get('map_bytes', '0') != '0', 120.0), \
            probe.status()
        probe.send_goal(35.0, 35.0)
        assert probe.wait_status(lambda s: s.get("state") == "reached", 180.0), probe.status()
        m = evaluate_path(terrain, plan_points(probe.plans[-1]), (35.0, 35.0))
        assert m.success and m.collision_rate == 0.0, m
        assert node.alive(), 'the node exited'
    finally:
        if probe is not None:
            probe.close()
        node.stop(grace=10.0)
