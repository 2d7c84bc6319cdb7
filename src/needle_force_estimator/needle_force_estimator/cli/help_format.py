"""The command-line tools' help: every option with its default (one formatter for all of them)."""

from __future__ import annotations

import argparse

__all__ = ['DefaultsHelpFormatter']


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Append ``(default: X)`` to an option's help when it has a default worth saying.

    ``None``, ``False`` (a flag) and an empty list say nothing; a help text that already names
    its default (``%(default)s`` or the word "default") is left as it is.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ''
        default = action.default
        if (default is None or default is False or default == [] or default == ()
                or default is argparse.SUPPRESS or 'default' in text
                or action.option_strings == [] and action.nargs in ('*', '+')):
            return text
        return f'{text} (default: %(default)s)' if text else '(default: %(default)s)'
