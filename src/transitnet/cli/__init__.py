"""The command line: `transitnet` (Typer + Rich), one module per command group.

Library modules never import from here; the commands call the library.
"""

from transitnet.cli.root import app, main

__all__ = ["app", "main"]
