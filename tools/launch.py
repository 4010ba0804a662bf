#!/usr/bin/env python3
"""Run the MDC system without the console scripts: the same as ``mdc-launch``.

``python3 tools/launch.py ...`` works from any Python: without rclpy it re-runs itself with the
project's ``.venv`` interpreter (made by ``make``).
"""

import sys

import _bootstrap

_bootstrap.ensure_venv(__file__)

from mdc_ros.launch import main  # noqa: E402

if __name__ == '__main__':
    sys.exit(main())
