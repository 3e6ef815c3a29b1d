"""``python -m fdident``: the ``fdident`` command line (:mod:`fdident.cli`)."""

from fdident.cli import console

console()
