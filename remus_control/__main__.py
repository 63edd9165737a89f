"""``python -m remus_control ARGS``: the ``remus-control`` command (the same exit codes)."""

import sys

from .cli import console_main

if __name__ == "__main__":
    sys.exit(console_main())
