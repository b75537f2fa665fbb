"""Shared CLI plumbing: consoles, the error guard that maps library errors to exit codes."""

from __future__ import annotations

import functools
import logging
import warnings
from typing import Callable, TypeVar

import typer
from rich.console import Console

from sketchmotion.errors import InputError, Interrupted, SketchMotionError

console = Console()
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable)

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def fail(message: str, code: int = EXIT_INPUT) -> "typer.Exit":
    """Print one red line to stderr and return the Exit to raise."""
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, markup=True, soft_wrap=True)
    return typer.Exit(code)


def guarded(func: F) -> F:
    """Run a command body, turning library errors into one red line and exit code 2 (input), 130 (Ctrl-C) or 1."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)
                return func(*args, **kwargs)
        except typer.Exit:
            raise
        except Interrupted as exc:  # the loop saved a checkpoint: the message says how to go on
            raise fail(_escape(str(exc)), EXIT_INTERRUPTED) from None
        except InputError as exc:
            raise fail(_escape(str(exc)), EXIT_INPUT) from None
        except SketchMotionError as exc:
            raise fail(_escape(str(exc)), EXIT_INTERNAL) from None
        except KeyboardInterrupt:
            raise fail("interrupted", EXIT_INTERRUPTED) from None
        except MemoryError:
            raise fail("out of memory", EXIT_INTERNAL) from None
        except Exception as exc:  # an internal error: still one line, exit 1
            logging.getLogger("sketchmotion").debug("internal error", exc_info=True)
            raise fail(f"internal error: {exc.__class__.__name__}: {_escape(str(exc))}", EXIT_INTERNAL) from None

    return wrapper  # type: ignore[return-value]


def _escape(text: str) -> str:
    from rich.markup import escape

    return escape(text.splitlines()[0] if text else "")
