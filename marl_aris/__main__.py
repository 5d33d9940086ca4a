"""``python -m marl_aris``."""

import sys

from marl_aris.cli import main

sys.exit(main())
