"""``python -m labkit.course COMMAND ...``: see :mod:`labkit.course.commands`."""

import sys

from labkit.course.commands import main

if __name__ == "__main__":  # importing this module (a docs or doctest walk) runs nothing
    sys.exit(main())
