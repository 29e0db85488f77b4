"""``python -m robo``: the command line."""
import sys

from robo.cli import main

if __name__ == "__main__":  # not when a worker process (robo reproduce --jobs) imports it again
    sys.exit(main())
