"""Session fixtures of the tests that use the standard tools (test/cli_helpers.py)."""

import pytest
from cli_helpers import Tools, build_workspace, find_tools


@pytest.fixture(scope='session')
def colcon_workspace(tmp_path_factory):
    """A colcon workspace with the checkout built in it (``install/mdc_ros``)."""
    return build_workspace(tmp_path_factory.mktemp('colcon-ws'))


@pytest.fixture(scope='session')
def ros2_tools(tmp_path_factory):
    """The official ROS 2 command-line tools (``cli_helpers.find_tools``), or a skip."""
    tools = find_tools(tmp_path_factory.mktemp('ros2-tools'))
    if not isinstance(tools, Tools):
        pytest.skip(tools)
    return tools
