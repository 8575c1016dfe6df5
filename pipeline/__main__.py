"""``python -m pipeline`` is ``pipe``."""

from pipeline.cli import entry

entry()
