"""``sketchmotion``: the Typer application. Each subcommand lives in its own module."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from sketchmotion import __version__

app = typer.Typer(
    name="sketchmotion",
    help="Bring a vector sketch to life from a text prompt.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"sketchmotion {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """Bring a vector sketch to life from a text prompt."""


def _register() -> None:
    import importlib

    for module_name in ("inspect_cmd", "normalize_cmd", "export_cmd", "animate_cmd", "estimate_cmd", "eval_cmd", "batch_cmd", "ablate_cmd"):
        try:
            module = importlib.import_module(f"sketchmotion_cli.{module_name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"sketchmotion_cli.{module_name}":
                continue
            raise
        module.register(app)


_register()


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
