"""``python -m labkit.course COMMAND ...``: see :mod:`labkit.course.commands`."""

import sys

from labkit.course.commands import main

sys.exit(main())
