"""``sketchmotion``: the Typer application. Each subcommand lives in its own module."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from sketchmotion import __version__

FULL_EXIT_VARIABLE = "SKETCHMOTION_FULL_EXIT"
"""Set to ``1`` for the interpreter's usual exit (:func:`exit_now` then calls ``sys.exit``)."""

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


def exit_status(code: object) -> tuple[int, str | None]:
    """``(status, message for stderr)`` of ``sys.exit(code)``: None is 0, an int (a bool too) is
    itself, anything else is printed and gives 1."""
    if code is None:
        return 0, None
    if isinstance(code, int):
        return code & 0xFF, None
    return 1, str(code)


def exit_now(code: object = 0) -> None:
    """End the process with ``code`` as ``sys.exit`` would, without the interpreter's teardown.

    Tearing down an interpreter that imported torch, diffusers and transformers (~3,800 modules)
    takes 1.2-2.0 s on our 2-core machine and does nothing a finished command needs. So: join the
    threads that are not daemons (what the interpreter does first), run the ``atexit`` handlers
    (Ray's shutdown, logging's flush, temporary folders), flush stdout and stderr, then
    ``os._exit``. Every file sketchmotion writes is complete (written to a temporary file,
    then renamed) before its command returns. ``SKETCHMOTION_FULL_EXIT=1`` exits the usual way.
    """
    import atexit
    import os
    import sys
    import threading

    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's; elsewhere exit the usual way
    if os.environ.get(FULL_EXIT_VARIABLE, "").strip() not in ("", "0") or run_exit_handlers is None:
        sys.exit(code)
    status, message = exit_status(code)
    main_thread = threading.main_thread()
    for thread in threading.enumerate():
        if thread is not main_thread and not thread.daemon:
            thread.join()
    run_exit_handlers()
    if message is not None:
        try:
            print(message, file=sys.stderr)
        except OSError:  # stderr refuses it too
            pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (| head) or stream
            pass
    os._exit(status)


def main() -> None:
    """Console-script entry point (ends the process through :func:`exit_now`)."""
    try:
        app()
    except SystemExit as exc:
        exit_now(exc.code)
    except OSError as exc:  # stdout refused the output (a full disk, a closed pipe): one line and status 1, not a traceback
        exit_now(f"error: cannot write the output: {exc.strerror or exc}")
    exit_now(0)


if __name__ == "__main__":
    main()
