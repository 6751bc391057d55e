"""``python -m slidingmodes``: the command line."""

from .cli import entry

entry()
