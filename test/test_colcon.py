"""The package builds with colcon as in a ROS 2 workspace, and what colcon installs runs.

A copy of the checkout goes to ``src/mdc_ros`` of a temporary workspace (so colcon never crawls
``.venv`` or writes into the checkout), ``colcon build --base-paths src`` builds it with the
ament_python build type (colcon-ros), and the install space must hold what ``ros2 run``, the
ament index and ``ros2 launch`` users rely on. The installed ``mdc-launch`` then runs an arm to
the goal with the environment ``install/setup.sh`` gives.
"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ros_helpers import free_domain_id, ros_env

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / 'colcon'


def source_files():
    """The checkout's files as git sees them (tracked, and new ones not ignored)."""
    listed = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split('\n')
    return [name for name in listed if name and (ROOT / name).is_file()]


def console_scripts():
    text = (ROOT / 'setup.py').read_text()
    return re.findall(r"'([\w-]+) = mdc_ros[\w.]*:main'", text)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    ws = tmp_path_factory.mktemp('colcon-ws')
    for name in source_files():
        target = ws / 'src' / 'mdc_ros' / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)
    build = subprocess.run([str(COLCON), 'build', '--base-paths', 'src', '--packages-select',
                            'mdc_ros'], cwd=ws, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert 'Finished <<< mdc_ros' in build.stdout
    return ws


def in_workspace(ws, command, env, timeout):
    """Run ``command`` (a shell line) after sourcing the workspace's install/setup.sh."""
    return subprocess.run(['bash', '-c', f'. install/setup.sh && {command}'], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_the_install_space_has_the_executables_the_index_marker_and_the_config(workspace):
    install = workspace / 'install' / 'mdc_ros'
    scripts = console_scripts()
    assert {'module_node', 'physics_node', 'monitor_node', 'mdc-launch'} <= set(scripts)
    for name in scripts:  # where `ros2 run mdc_ros <name>` looks
        path = install / 'lib' / 'mdc_ros' / name
        assert path.is_file() and path.stat().st_mode & 0o111, name
    share = install / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'mdc_ros').is_file()
    assert (share / 'mdc_ros' / 'package.xml').is_file()
    assert (share / 'mdc_ros' / 'config' / 'mdc.yaml').is_file()
    assert (share / 'mdc_ros' / 'config' / 'mdc.rviz').is_file()  # rviz2 -d <it>
    assert not (workspace / 'src' / 'mdc_ros' / 'build').exists()  # built out of the source


def test_the_installed_mdc_launch_reaches_the_goal(workspace):
    env = ros_env(free_domain_id())
    env.pop('PYTHONPATH', None)
    where = in_workspace(workspace, f'{sys.executable} -c "import mdc_ros; '
                         'print(mdc_ros.__file__)"', env, 60)
    assert where.returncode == 0, where.stderr
    assert where.stdout.strip().startswith(str(workspace / 'install')), where.stdout
    run = in_workspace(workspace, 'exec install/mdc_ros/lib/mdc_ros/mdc-launch --quiet '
                       '--duration 60', env, 120)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert 'mdc-launch: goal reached (lockstep, 3 modules, law p, exit code 0)' in run.stdout
