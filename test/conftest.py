"""The suite's hypothesis profile, and session fixtures of the tests that use the standard tools
(test/cli_helpers.py)."""

import os

import pytest
from cli_helpers import Tools, build_workspace, find_tools
from hypothesis import settings

# Every run draws the same examples: a failure in CI is one a developer sees at home, and no
# local example database (.hypothesis/) changes what a run tries. A found failure is kept as an
# @example on its test. HYPOTHESIS_PROFILE=explore draws fresh examples (and keeps a database).
settings.register_profile('repeatable', derandomize=True, database=None)
settings.register_profile('explore', derandomize=False)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'repeatable'))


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
