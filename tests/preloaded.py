"""Imported by the server of ``tests/preload.py`` before it forks a command's process: what the
commands' processes share, loaded once."""

from preload import warm

warm()
