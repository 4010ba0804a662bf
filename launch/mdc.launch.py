"""The MDC system for ``ros2 launch``: the node processes ``mdc-launch`` starts, as launch_ros
Nodes, without its observer, verdict, record or scripted faults (docs/ros.md, "Two front ends").

    ros2 launch mdc_ros mdc.launch.py modules:=4 mode:=realtime goal:='[100.0, 150.0]'
    ros2 launch mdc_ros mdc.launch.py --show-args

The arguments are ``mdc-launch``'s options (``mdc_ros.launch.system.ARGUMENTS``), checked
by the same code before any node starts: a bad one ends the launch with the reason.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from mdc_ros.interface.process import PARENT_ENV
from mdc_ros.interface.topics import NAMESPACE
from mdc_ros.launch import system


def parameter(value):
    """A value for launch_ros, which reads a bare string as YAML: strings stay strings."""
    return ParameterValue(value, value_type=str) if isinstance(value, str) else value


def node_actions(context):
    values = {a.name: LaunchConfiguration(a.name).perform(context) for a in system.ARGUMENTS}
    config, overrides, options = system.resolve_launch(values)  # ConfigError: launch fails
    # every node dies with this launch process, even when it is SIGKILLed; one BLAS thread per
    # process, as mdc-launch has it (the nodes' matrices are small)
    env = {PARENT_ENV: str(os.getpid())}
    env.update({name: '1' for name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS')
                if name not in context.environment})
    return [
        Node(package='mdc_ros', executable=spec.executable,
             name=spec.name if spec.renames else None, namespace=NAMESPACE,
             arguments=list(spec.arguments),
             parameters=[*([spec.params_file] if spec.params_file is not None else []),
                         *([{k: parameter(v) for k, v in spec.parameters.items()}]
                           if spec.parameters else [])],
             respawn=options.respawn, respawn_delay=options.respawn_delay,
             additional_env=env, output='screen')
        for spec in system.nodes(config, overrides, params_file=options.params_file,
                                 isolation=options.isolation, containers=options.containers,
                                 bag=options.bag,
                                 foxglove=options.foxglove)
    ]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(a.name, default_value=a.default, description=a.description)
          for a in system.ARGUMENTS),
        OpaqueFunction(function=node_actions),
    ])
