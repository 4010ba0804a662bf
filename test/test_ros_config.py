"""Configuration: the parameter table, config/mdc.yaml, refusal of bad values (exit code 2),
and the launcher's promise that no child outlives it, even when it is SIGKILLed."""

import math
import os
import signal
import subprocess
import sys

import pytest
import yaml
from ros_helpers import ROOT, Launch, alive, free_domain_id, ros_env, wait_until

from mdc_ros.interface import params, topics
from mdc_ros.interface.params import Mode, Topology
from mdc_ros.launch import parse_args, resolve, ros_value
from mdc_ros.launch.config import build_parser, read_params_file, section_matches
from mdc_ros.nodes.params import descriptor


def test_config_file_holds_the_table_defaults():
    document = yaml.safe_load((ROOT / 'config' / 'mdc.yaml').read_text())
    values = {}
    for section in ('/**', '/mdc/physics', '/mdc/monitor'):
        values.update(document[section]['ros__parameters'])
    expected = params.defaults()
    del expected['index']  # one per module node, given by the launcher (-p index:=i)
    del expected['bag']  # the recorder's output directory, one per run (mdc-launch --bag)
    for name in ('foxglove_host', 'foxglove_port', 'foxglove_rate'):  # the bridge's alone
        del expected[name]  # (mdc-launch --foxglove PORT, or -p on foxglove_node)
    # an empty default (none) is a comment: rcl's parser gives `[]` no type an array takes
    for name in ('joint_limits', 'obstacles'):
        assert expected.pop(name) == [] and f'# {name}: (none)' in (
            ROOT / 'config' / 'mdc.yaml').read_text()
    assert values == expected
    # /** holds the shared table and every module parameter but index (no section name matches
    # the n module nodes alone): what the modules share with the physics (topology,
    # join_timeout), with the monitor (the law and its parameters), and their own
    # (delay_margin)
    shared = set(params.SHARED) | set(params.MODULE) - {'index', 'joint_limits', 'obstacles'}
    assert set(document['/**']['ros__parameters']) == shared  # the empty ones: comments there


def test_the_shipped_config_file_is_the_generated_one():
    # regenerate with: python -m mdc_ros.interface.params > config/mdc.yaml
    assert (ROOT / 'config' / 'mdc.yaml').read_text() == params.yaml_text()


def test_the_launcher_options_are_the_tables_and_its_own():
    options = {o for a in build_parser()._actions for o in a.option_strings}
    assert options == {
        '-h', '--help', '--modules', '--lengths', '--goal', '--initial', '--dof-per-module',
        '--gain', '--dt', '--mode', '--topology', '--law', '--tolerance', '--state-rate',
        '--command-timeout', '--gui', '--joint-limits', '--obstacles', '--k-null', '--isolation',
        '--containers',
        '--domain-id', '--network',
        '--duration', '--keep-running', '--params-file', '--record', '--plot', '--bag',
        '--log-dir', '--quiet', '--kill-module', '--at', '--respawn', '--respawn-delay',
        '--transport', '--wait-for', '--foxglove'}
    args = parse_args(['--modules', '2', '--initial', '90', '0', '--tolerance', '0.5', '--gui',
                       '--mode', 'realtime', '--dof-per-module', '1'])
    config, overrides = resolve(args)
    assert overrides == {'n_modules': 2, 'lengths': [100.0, 100.0], 'dof_per_module': 1,
                         'initial': [math.pi / 2, 0.0], 'mode': 'realtime',
                         'goal_tolerance': 0.5, 'gui': True}
    assert config.mode is Mode.REALTIME and config.topology is Topology.NEIGHBOUR


def test_every_parameter_has_a_description_and_a_range():
    for param in params.TABLE.values():
        described = descriptor(param)
        assert described.description
        if isinstance(param.default, int | float) and not isinstance(param.default, bool):
            assert described.floating_point_range or described.integer_range, param.name


@pytest.mark.parametrize(
    ('values', 'message'),
    [
        ({'n_modules': 0}, 'n_modules must be in [1, 128], got 0'),
        ({'gain': -1.0}, 'gain must be in [1e-06, 1000], got -1.0'),
        ({'dt': 0.0}, 'dt must be in [0.0001, 1], got 0.0'),
        ({'lengths': [100.0, -5.0]}, 'lengths must have entries in'),
        ({'n_modules': 3, 'lengths': [100.0, 100.0]}, 'lengths must have n_modules = 3 entries'),
        ({'mode': 'fast'}, "mode must be one of lockstep, realtime, got 'fast'"),
        ({'gain': math.nan}, 'gain must be in'),
        ({'gain': 'big'}, 'gain must be a double'),
        ({'n_modules': 2, 'index': 3}, 'index must be in 1..n_modules = 2, got 3'),
    ],
)
def test_check_refuses_bad_values_with_a_clear_message(values, message):
    with pytest.raises(params.ConfigError, match=message.replace('[', r'\[').replace('(', r'\(')):
        params.check(values)


def test_launcher_resolves_defaults_file_and_command_line(tmp_path):
    config, overrides = resolve(parse_args([]))
    assert overrides == {} and config.lengths == [100.0] * 3 and config.mode == 'lockstep'
    assert config.initial == [math.radians(-1.0), 0.0, 0.0]
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    gain: 2.0\n')
    config, overrides = resolve(parse_args(['--params-file', str(path), '--modules', '6']))
    assert config.gain == 2.0 and config.n_modules == 6 and len(config.lengths) == 6
    assert config.initial == [math.radians(-1.0)] + [0.0] * 5
    assert 'gain' not in overrides  # the file's own value reaches the nodes through the file
    assert ros_value([math.radians(-1.0), 0.0]) == '[-0.017453292519943295,0.0]'
    assert ros_value("/tmp/a: b#c'd") == "'/tmp/a: b#c''d'"  # a YAML string, whatever it holds


def test_the_rviz_config_reads_what_the_system_publishes():
    # the robot model from the latched URDF (a volatile reader would never get it), the
    # markers, base_link fixed, and the goal tool on the topic the physics reads
    manager = yaml.safe_load((ROOT / 'config' / 'mdc.rviz').read_text())['Visualization Manager']
    displays = {d['Class'].split('/')[-1]: d for d in manager['Displays']}
    model = displays['RobotModel']
    assert model['Description Source'] == 'Topic'
    assert model['Description Topic']['Value'] == topics.DESCRIPTION_TOPIC
    assert model['Description Topic']['Durability Policy'] == 'Transient Local'
    markers = f'{topics.NAMESPACE}/{topics.MARKERS_TOPIC}'
    assert displays['MarkerArray']['Topic']['Value'] == markers
    assert manager['Global Options']['Fixed Frame'] == topics.BASE_FRAME
    [goal_tool] = [t for t in manager['Tools'] if t['Class'].endswith('/SetGoal')]
    assert goal_tool['Topic']['Value'] == topics.GOAL_POSE_TOPIC
    assert goal_tool['Topic']['Durability Policy'] == 'Volatile'  # as the physics reads it


def test_params_file_sections_apply_as_rcl_matches_them(tmp_path):
    assert section_matches('/**', '/mdc/physics') and section_matches('**', '/mdc/physics')
    assert section_matches('/**/physics', '/mdc/physics')
    assert section_matches('/*/monitor', '/mdc/monitor')
    assert not section_matches('/other/physics', '/mdc/physics')
    assert not section_matches('/mdc/module_2', '/mdc/physics')
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    gain: 2.0\n    dt: 0.02\n'
                    '/**/physics:\n  ros__parameters:\n    substeps: 8\n'
                    '/mdc/monitor:\n  ros__parameters:\n    motion_tol: 0.01\n'
                    '/mdc/module_2:\n  ros__parameters:\n    gain: 9.0\n'
                    '/elsewhere/physics:\n  ros__parameters:\n    substeps: 1\n')
    assert read_params_file(path) == {'gain': 2.0, 'dt': 0.02, 'substeps': 8,
                                      'motion_tol': 0.01}
    path.write_text('/**:\n  gain: 2.0\n')  # no ros__parameters
    with pytest.raises(params.ConfigError, match='not a valid ROS parameter file'):
        read_params_file(path)


def run(command, domain, timeout=60):
    return subprocess.run(command, cwd=ROOT, env=ros_env(domain), capture_output=True,
                          text=True, timeout=timeout)


def test_the_launcher_takes_boost_in_either_topology_but_not_the_spatial_arms_neighbours(
        tmp_path):
    for topology in Topology:
        config, overrides = resolve(parse_args(['--law', 'boost', '--topology', topology]))
        assert config.law == 'boost' and config.topology is topology
        assert overrides == {'law': 'boost', 'topology': topology.value}
        assert params.law_of(config) == params.Law('boost')
    config, _ = resolve(parse_args(['--law', 'boost', '--topology', 'global',
                                    '--dof-per-module', '2', '--goal', '0', '100', '100']))
    assert config.law == 'boost' and config.dof_per_module == 2
    result = run([sys.executable, '-m', 'mdc_ros.launch', '--law', 'boost', '--dof-per-module',
                  '2', '--topology', 'neighbour', '--goal', '0', '100', '100'], 0, 20)
    assert result.returncode == 2
    assert ('law boost on the spatial arm (dof_per_module 2) needs its 3 x 3 alignment matrix'
            in result.stderr), result.stderr


def test_launcher_refuses_a_bad_parameter_file_before_starting_anything(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('/**:\n  ros__parameters:\n    gain: -1.0\n')
    result = run([sys.executable, '-m', 'mdc_ros.launch', '--params-file', str(path)], 0, 20)
    assert result.returncode == 2
    assert 'bad configuration: gain must be in [1e-06, 1000], got -1.0' in result.stderr


@pytest.mark.ros
def test_a_node_refuses_a_bad_value_and_the_launcher_fails_fast(tmp_path):
    domain = free_domain_id()
    path = tmp_path / 'bad-module.yaml'
    # only module_2 reads this section, the launcher does not: the node itself refuses it
    path.write_text('/mdc/module_2:\n  ros__parameters:\n    gain: 0.0\n')
    launch = Launch(tmp_path, domain, '--params-file', path, '--duration', 60)
    try:
        assert launch.wait(40) == 2
    finally:
        launch.stop()
    assert 'module_2 exited with code 2' in launch.stderr()
    assert 'module: bad parameter: gain must be in [1e-06, 1000], got 0.0' in launch.stderr()


@pytest.mark.ros
@pytest.mark.parametrize(
    ('node', 'args', 'message'),
    [
        ('physics', ['-p', 'n_modules:=2'], 'lengths must have n_modules = 2 entries, got 3'),
        ('monitor', ['-p', 'gain:=1'], 'gain must be a double (write 1.0, not 1'),
        ('module', ['-p', 'index:=0'], 'index must be in [1, 128], got 0'),
        ('physics', ['-p', 'mode:=fast'], "mode must be one of lockstep, realtime, got 'fast'"),
        ('physics', ['-p', 'dt:=0.0'], 'dt must be in [0.0001, 1], got 0.0'),
        ('module', ['-p', 'gain:=-2.0'], 'gain must be in [1e-06, 1000], got -2.0'),
        ('monitor', ['-p', 'n_modules:=0'], 'n_modules must be in [1, 128], got 0'),
        ('physics', ['-p', 'lengths:=[100.0,-1.0,100.0]'], 'lengths must have entries in'),
        ('module', ['-p', 'law:=pd'], "law must be one of p, pi, pid, boost, got 'pd'"),
        ('monitor', ['-p', 'ki:=-1.0'], 'ki must be in [0, 1000], got -1.0'),
    ],
)
def test_nodes_refuse_bad_parameters_with_exit_code_2(node, args, message):
    command = [sys.executable, '-m', f'mdc_ros.nodes.{node}', '--ros-args',
               '-r', '__ns:=/mdc', *args]
    result = run(command, free_domain_id())
    assert result.returncode == 2, result.stderr
    assert f'{node}: bad parameter: {message}' in result.stderr


@pytest.mark.ros
def test_children_die_when_the_launcher_is_killed(tmp_path):
    launch = Launch(tmp_path, free_domain_id(), '--keep-running', '--duration', 120)
    try:
        children = wait_until(lambda: len(launch.remember_children()) >= 5 and
                              launch.remember_children(), 20, 'the children')
        wait_until(lambda: 'waiting' in launch.stderr() or 't=' in launch.stderr(), 20,
                   'the launcher running')
        os.kill(launch.pid, signal.SIGKILL)
        launch.process.wait(5)
        wait_until(lambda: not any(alive(p) for p in children), 15, 'no orphan left')
    finally:
        launch.stop()


@pytest.mark.parametrize('args, message', [
    (['--isolation', 'containers', '--containers', '0'], '--containers must be >= 1, got 0'),
    (['--isolation', 'containers', '--containers', '4'],
     '--containers 4 is more containers than modules (3)'),
    (['--containers', '2'], '--containers goes with isolation containers, not process'),
])
def test_the_launcher_refuses_a_container_count_that_does_not_fit_before_starting(args,
                                                                                 message):
    result = run([sys.executable, '-m', 'mdc_ros.launch', *args], 0, 20)
    assert result.returncode == 2
    assert message in result.stderr, result.stderr
    assert 'physics' not in result.stderr  # nothing was started
