"""Shared start of the scripts in tools/: the repository on sys.path, and the project's .venv.

``python3 tools/<script>.py ...`` works from any Python: without rclpy it re-runs the script
with the ``.venv`` interpreter (made by ``make``).
"""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ensure_venv(script):
    """Put the repository on sys.path; re-exec ``script`` in .venv when rclpy is missing."""
    sys.path.insert(0, str(ROOT))
    try:
        import rclpy  # noqa: F401
    except ImportError:
        venv = ROOT / '.venv' / 'bin' / 'python'
        # sys.prefix, not the interpreter's path: .venv/bin/python links to the system one
        if not venv.exists() or Path(sys.prefix).resolve() == venv.parents[1].resolve():
            sys.exit(f'{Path(script).name}: rclpy is not importable; run `make` first (it makes '
                     '.venv)')
        os.execv(str(venv), [str(venv), script, *sys.argv[1:]])
