"""The `tribo` command line, one module per command: `tune`, `run` (run and identify),
`serve`, `accounts` (user and token), `plant`, `robustness`, `report`; `command` puts them
together (`main`, the console script's entry point); `arguments`, `input` and `rig` are
what the commands share (options, refusals, the rig they run on)."""

from tribo.server.cli.command import main

__all__ = ["main"]
