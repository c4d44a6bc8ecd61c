"""`python -m transitnet.cli`: the `transitnet` command."""

from transitnet.cli.root import app

if __name__ == "__main__":  # pragma: no cover
    app()
