"""``python -m pneumo_cli``: the ``pneumo`` command line."""
import sys

from pneumo_cli.cli import main

sys.exit(main())
