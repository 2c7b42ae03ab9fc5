"""``python -m pneumo_cli``: the ``pneumo`` command line."""
from pneumo_cli.cli import script

script()
