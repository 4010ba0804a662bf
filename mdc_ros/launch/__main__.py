"""``python -m mdc_ros.launch``: the same as ``mdc-launch``."""

import sys

from . import main

sys.exit(main())
