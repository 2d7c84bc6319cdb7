"""The executables that are not nodes: parse the command line, call the workflow, print.

- `process_bag`, `identify`, `bag_recorder` (`recorder`), `bag_player` (`player`), `rerun_view`.
- `help_format`: every option's default in their ``--help``.
"""
