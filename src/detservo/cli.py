"""The ``detservo`` command line: a thin typer layer over the stage APIs.

Each command parses its options, calls one stage function and prints the result.
Errors a user can act on (:class:`detservo.errors.DetservoError`) are printed as
one line on stderr with a non-zero exit; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from detservo.errors import DetservoError

app = typer.Typer(
    name="detservo",
    help="From labelled images to a robot that grasps.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
data_app = typer.Typer(help="Datasets: import, export, validate, split, stats, preview, synth.", no_args_is_help=True)
app.add_typer(data_app, name="data")

_state = {"debug": False}


@app.callback()
def _root(debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks.")] = False):
    _state["debug"] = debug


def main(argv: list[str] | None = None) -> int:
    """Console entry point: run the app, turning DetservoError into one line + exit 1."""
    try:
        app(args=argv, standalone_mode=False)
    except DetservoError as exc:
        if _state["debug"]:
            raise
        typer.echo(f"error: {exc}", err=True)
        return 1
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 130
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        return 130
    except Exception as exc:  # click usage errors
        import click

        if isinstance(exc, click.ClickException):
            exc.show()
            return exc.exit_code
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
