"""The `tilde-policy` command line: thin commands over tilde_policy.

Each command lives in its own module with a `register(subparsers)` that adds its parser and its
handler; a command parses, calls the library, and prints what it returns. app.py holds the parser
and the one place errors become exit codes.
"""

from tilde_policy.cli.app import build_parser, main

__all__ = ["build_parser", "main"]
