#!/usr/bin/env python3
"""Run the MDC system without the console scripts: the same as ``mdc-launch``.

``python3 tools/launch.py ...`` works from any Python: without rclpy it re-runs itself with the
project's ``.venv`` interpreter (made by ``make``).
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

try:
    import rclpy  # noqa: F401
except ImportError:
    venv = ROOT / '.venv' / 'bin' / 'python'
    if not venv.exists() or Path(sys.executable).resolve() == venv.resolve():
        sys.exit('tools/launch.py: rclpy is not importable; run `make` first (it makes .venv)')
    os.execv(str(venv), [str(venv), __file__, *sys.argv[1:]])

from mdc_ros.launch import main  # noqa: E402

if __name__ == '__main__':
    sys.exit(main())
