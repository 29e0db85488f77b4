"""``python -m robo``: the command line."""
import sys

from robo.cli import main

sys.exit(main())
