"""``python -m remus_control ARGS``: the ``remus-control`` command (the same exit codes)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
