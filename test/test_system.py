"""The one description of the system (``launch.system``) both front ends start, and the launch
file's arguments read with mdc-launch's checks: no ROS, no processes."""

import re
from pathlib import Path

import pytest

from mdc_ros.interface import params
from mdc_ros.launch import system

ROOT = Path(__file__).resolve().parents[1]


def checked(**values):
    return params.check({**params.defaults(), **values})


def by_name(specs):
    return {spec.name: spec for spec in specs}


def test_a_process_per_module_each_its_index_the_overrides_after_the_params_file(tmp_path):
    file = tmp_path / 'run.yaml'
    specs = system.nodes(checked(), {'gain': 2.0}, params_file=file, wait_for=('launcher',))
    assert [s.name for s in specs] == ['physics', 'monitor', 'module_1', 'module_2', 'module_3']
    named = by_name(specs)
    assert named['module_2'].parameters == {'gain': 2.0, 'index': 2}
    assert named['module_2'].ros_args == ['--params-file', str(file.resolve()), '-p',
                                          'gain:=2.0', '-p', 'index:=2']
    assert named['physics'].parameters['wait_for'] == 'monitor,launcher'
    assert (named['monitor'].executable, named['monitor'].module) == ('monitor_node',
                                                                       'mdc_ros.nodes.monitor')
    assert all(s.renames and not s.arguments for s in specs)


def test_without_the_launcher_the_physics_waits_for_the_monitor_alone():
    named = by_name(system.nodes(checked(), {}))
    assert named['physics'].parameters == {'wait_for': 'monitor'}
    assert named['monitor'].ros_args == []


@pytest.mark.parametrize('topology', ['neighbour', 'global'])
def test_threads_is_one_container_which_in_the_neighbour_topology_hands_out_the_joints(topology):
    specs = system.nodes(checked(topology=topology), {}, isolation='threads')
    named = by_name(specs)
    assert [s.name for s in specs] == ['physics', 'monitor', 'modules']
    container = named['modules']
    assert (container.executable, container.arguments, container.renames) == (
        'container_node', ('1', '2', '3'), False)
    physics = named['physics'].parameters
    if topology == 'neighbour':
        assert physics == {'wait_for': 'monitor,container'}
    else:
        assert physics == {'wait_for': 'monitor'}


def test_a_bag_adds_the_recorder_first_and_the_physics_waits_for_it(tmp_path):
    specs = system.nodes(checked(), {}, bag=tmp_path / 'bag')
    assert specs[0].name == 'recorder'
    assert specs[0].parameters == {'bag': str((tmp_path / 'bag').resolve())}
    assert by_name(specs)['physics'].parameters['wait_for'] == 'monitor,recorder'


def test_a_foxglove_port_adds_the_bridge_which_nobody_waits_for():
    specs = system.nodes(checked(), {'gain': 2.0}, foxglove=8790, wait_for=('launcher',))
    named = by_name(specs)
    assert named['foxglove'].parameters == {'gain': 2.0, 'foxglove_port': 8790}
    assert named['foxglove'].executable == 'foxglove_node'
    assert named['physics'].parameters['wait_for'] == 'monitor,launcher'
    _, _, options = system.resolve_launch({'foxglove': '8790'})
    assert options.foxglove == 8790
    assert system.resolve_launch({})[2].foxglove is None


def test_every_executable_is_a_console_script_of_its_module():
    scripts = dict(re.findall(r"'(\w+_node) = (mdc_ros\.nodes\.\w+):main'",
                              (ROOT / 'setup.py').read_text()))
    specs = system.nodes(checked(), {}, isolation='threads', bag='b')
    specs += system.nodes(checked(), {})
    assert {s.executable: s.module for s in specs}.items() <= scripts.items()


# the launch file's arguments --------------------------------------------------------------------
def test_launch_arguments_are_read_as_mdc_launch_reads_its_options():
    config, overrides, options = system.resolve_launch(
        {'modules': '4', 'goal': '[100, 150]', 'mode': 'realtime', 'initial': '[90, 0, 0, 0]',
         'respawn': 'true', 'isolation': 'threads'})
    # typed as the nodes declare them: doubles stay doubles, angles in rad, modes strings
    assert overrides['goal'] == [100.0, 150.0] and all(type(v) is float
                                                       for v in overrides['goal'])
    assert overrides['n_modules'] == 4 and overrides['lengths'] == [100.0] * 4
    assert overrides['initial'] == pytest.approx([1.5707963, 0.0, 0.0, 0.0])
    assert overrides['mode'] == 'realtime' and type(overrides['mode']) is str
    assert config.mode is params.Mode.REALTIME
    assert (options.respawn, options.isolation, options.params_file) == (True, 'threads', None)


def test_an_empty_argument_is_not_given_and_the_params_file_counts(tmp_path):
    file = tmp_path / 'run.yaml'
    file.write_text('/**:\n  ros__parameters:\n    gain: 0.5\n')
    config, overrides, options = system.resolve_launch({'gain': '', 'params_file': str(file)})
    assert (config.gain, overrides, options.params_file) == (0.5, {}, file.resolve())


@pytest.mark.parametrize('values, message', [
    ({'modules': '0'}, 'launch argument modules:=0 refused: n_modules must be in [1, 128], '
                       'got 0'),
    ({'tolerance': '-1'}, 'launch argument tolerance:=-1 refused: goal_tolerance must be in'),
    ({'mode': 'fast'}, "launch argument mode:=fast refused: mode must be one of lockstep, "
                       "realtime, got 'fast'"),
    ({'goal': '100'}, "launch argument goal must be a list such as [1.0, 2.0], got '100'"),
    ({'modules': '[3]'}, 'launch argument modules must be one value, not a list'),
    ({'initial': '[a, 0, 0]'}, 'launch argument initial must be numbers'),
    ({'goal': '[1, 2'}, 'launch argument goal must be YAML'),
    ({'lengths': '[100.0, 100.0]'}, 'lengths must have n_modules = 3 entries'),
    ({'goal': '[0, 0]'}, 'goal refused: goal (0, 0) is at the base: module 1 has no view of it'),
    ({'goal': '[0.0, 400.0]', 'tolerance': '0.5'},
     'goal refused: goal (0, 400) is beyond the reach of the live joints: 400 from (0, 0), '
     'outside the workspace: annulus around (0, 0), radii [0, 300]'),
    ({'modules': '2', 'lengths': '[300, 100]', 'goal': '[0, 150]'},
     'goal refused: goal (0, 150) is beyond the reach of the live joints: 150 from (0, 0), '
     'outside the workspace: annulus around (0, 0), radii [200, 400]'),
    ({'isolation': 'fibres'}, 'launch argument isolation must be one of process, threads, '
     'containers'),
    ({'respawn': 'maybe'}, "launch argument respawn must be true or false, got 'maybe'"),
    ({'respawn_delay': '-1'}, "launch argument respawn_delay must be >= 0 s, got '-1'"),
    ({'foxglove': '70000'}, "launch argument foxglove must be a port in 1..65535, got '70000'"),
    ({'foxglove': 'yes'}, "launch argument foxglove must be a port in 1..65535, got 'yes'"),
])
def test_a_bad_launch_argument_is_refused_by_name(values, message):
    with pytest.raises(params.ConfigError) as refused:
        system.resolve_launch(values)
    assert message in str(refused.value)


def test_a_goal_no_module_can_close_in_a_params_file_is_refused(tmp_path):
    file = tmp_path / 'run.yaml'
    file.write_text('/**:\n  ros__parameters:\n    goal: [0.0, 0.0]\n')
    with pytest.raises(params.ConfigError, match=r'^goal refused: goal \(0, 0\) is at the base'):
        system.resolve_launch({'params_file': str(file)})
    assert system.resolve_launch({'params_file': str(file), 'goal': '[0, 300]'})[0].goal == [
        0.0, 300.0]  # the launch argument overrides the file: on the rim, reachable


@pytest.mark.parametrize('n, k', [(7, 2), (24, 3), (5, 5), (121, 2)])
def test_containers_host_contiguous_runs_of_every_module_once(n, k):
    runs = system.container_runs(n, k)
    assert [m for run in runs for m in run] == list(range(1, n + 1))
    assert max(map(len, runs)) - min(map(len, runs)) <= 1


@pytest.mark.parametrize('topology', ['neighbour', 'global'])
def test_several_containers_each_its_run_and_the_physics_waits_for_every_one(topology):
    specs = system.nodes(checked(n_modules=5, lengths=[50.0] * 5, initial=[0.0] * 5,
                                 topology=topology), {}, isolation='containers', containers=2)
    named = by_name(specs)
    assert [s.name for s in specs] == ['physics', 'monitor', 'modules_1', 'modules_2']
    assert named['modules_1'].arguments == ('--name', 'container_1', '1', '2', '3')
    assert named['modules_2'].arguments == ('--name', 'container_2', '4', '5')
    assert not named['modules_2'].renames
    physics = named['physics'].parameters
    if topology == 'neighbour':
        assert physics == {'wait_for': 'monitor,container_1,container_2'}
    else:
        assert physics == {'wait_for': 'monitor'}


def test_one_container_of_containers_is_threads():
    assert system.nodes(checked(), {}, isolation='containers', containers=1) == system.nodes(
        checked(), {}, isolation='threads')


@pytest.mark.parametrize('isolation, containers, message', [
    ('containers', 0, '--containers must be >= 1, got 0'),
    ('containers', -2, '--containers must be >= 1, got -2'),
    ('containers', 4, '--containers 4 is more containers than modules \\(3\\)'),
    ('process', 2, '--containers goes with isolation containers, not process'),
    ('threads', 1, '--containers goes with isolation containers, not threads'),
])
def test_a_container_count_that_does_not_fit_is_refused_by_name(isolation, containers, message):
    from mdc_ros.launch.config import container_count

    with pytest.raises(params.ConfigError, match=message):
        container_count(isolation, containers, 3)


def test_the_default_container_count_is_the_cores_at_most_one_per_module():
    from mdc_ros.launch.config import container_count, cores

    assert container_count('containers', None, 100) == min(cores(), 100)
    assert container_count('containers', None, 1) == 1
    assert (container_count('process', None, 9), container_count('threads', None, 9)) == (0, 1)


def test_the_launch_file_takes_a_container_count_and_refuses_a_bad_one():
    _, _, options = system.resolve_launch({'modules': '6', 'isolation': 'containers',
                                           'containers': '3'})
    assert (options.isolation, options.containers) == ('containers', 3)
    for text, message in (('x', 'launch argument containers must be a whole number'),
                          ('9', 'launch argument containers 9 is more containers than modules'),
                          ('0', 'launch argument containers must be >= 1')):
        with pytest.raises(params.ConfigError, match=message):
            system.resolve_launch({'modules': '6', 'isolation': 'containers',
                                   'containers': text})
    with pytest.raises(params.ConfigError, match='containers goes with isolation containers'):
        system.resolve_launch({'containers': '2'})
