"""Shared CLI plumbing: consoles, the error guard that maps library errors to exit codes, and the
checks every command runs on its options and output paths before any work starts.

Rich reads ``[...]`` as markup, so text that is not ours (paths, prompts, ids, library messages)
is escaped wherever it meets Rich: :func:`fail` escapes its whole message, :func:`say` and
:func:`warn` print plain text, :func:`markup_safe` escapes a piece of a styled line.
"""

from __future__ import annotations

import functools
import logging
import math
import warnings
from pathlib import Path
from typing import Callable, Optional, Sequence, TypeVar

import typer
from rich.console import Console

from sketchmotion.errors import InputError, Interrupted, SketchMotionError
from sketchmotion.host_memory import keep_freed_memory

console = Console()
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable)

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def markup_safe(text: object) -> str:
    """``text`` with Rich markup escaped (``[/x]`` prints as ``[/x]``), for a piece of a styled line."""
    from rich.markup import escape

    return escape(str(text))


def fail(message: str, code: int = EXIT_INPUT) -> "typer.Exit":
    """Print one red line to stderr (``message`` as plain text, its first line) and return the Exit to raise."""
    err_console.print(f"[bold red]error:[/] {markup_safe(_first_line(message))}", highlight=False, markup=True, soft_wrap=True)
    return typer.Exit(code)


def say(message: str, style: str | None = None, *, stderr: bool = False) -> None:
    """Print ``message`` as plain text (never read as markup), in ``style`` when given."""
    (err_console if stderr else console).print(message, style=style, markup=False, highlight=False, soft_wrap=True)


def warn(message: str) -> None:
    """A yellow line on stderr (a library warning, printed as plain text)."""
    say(message, "yellow", stderr=True)


def guarded(func: F) -> F:
    """Run a command body, turning library errors into one red line and exit code 2 (input), 130 (Ctrl-C) or 1."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        keep_freed_memory()  # large CPU buffers reused, not page-faulted afresh every step (sketchmotion.host_memory)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", FutureWarning)
                return func(*args, **kwargs)
        except typer.Exit:
            raise
        except Interrupted as exc:  # the loop saved a checkpoint: the message says how to go on
            raise fail(str(exc), EXIT_INTERRUPTED) from None
        except InputError as exc:
            raise fail(str(exc), EXIT_INPUT) from None
        except SketchMotionError as exc:
            raise fail(str(exc), EXIT_INTERNAL) from None
        except KeyboardInterrupt:
            raise fail("interrupted", EXIT_INTERRUPTED) from None
        except MemoryError:
            raise fail("out of memory", EXIT_INTERNAL) from None
        except Exception as exc:  # an internal error: still one line, exit 1
            logging.getLogger("sketchmotion").debug("internal error", exc_info=True)
            raise fail(f"internal error: {exc.__class__.__name__}: {_first_line(str(exc))}", EXIT_INTERNAL) from None

    return wrapper  # type: ignore[return-value]


def check_finite_options(**values: Optional[float]) -> None:
    """Refuse (a red line, exit 2) any of the float options given by name that is NaN or infinite.

    Click's ranges let ``inf`` (above any minimum) and ``nan`` (compares false) through; called at
    the top of a command, before anything loads. Names are the parameters' (``lambda_arap``).
    """
    for name, value in values.items():
        if value is not None and not math.isfinite(value):
            raise fail(f"--{name.replace('_', '-')} must be a finite number, got {value}")


def check_output_file(path: Optional[Path], option: str = "--output") -> None:
    """Refuse an output file that cannot be written: an existing folder, or a parent that is a file
    (or not writable). Writes nothing; missing folders on the way are created when writing."""
    if path is None:
        return
    if path.is_dir():
        raise fail(f"{option} {path} is a folder; give a file name")
    _check_writable(path)


def check_output_folder(path: Optional[Path], option: str) -> None:
    """Refuse an output folder that cannot be made: an existing file, or a parent that is a file."""
    if path is None:
        return
    if path.exists() and not path.is_dir():
        raise fail(f"{option} {path} is a file, not a folder")
    _check_writable(path)


def check_outputs(outputs: Optional[Sequence[str]]) -> None:
    """Check ``-o`` outputs of an animation (format by extension, not given twice, writable place)
    with :func:`sketchmotion.writers.check_outputs`; its errors exit 2 through :func:`guarded`."""
    if not outputs:
        return
    from sketchmotion.writers import check_outputs as check_animation_outputs

    check_animation_outputs(list(outputs))


def _check_writable(path: Path) -> None:
    from sketchmotion.errors import OutputPathError
    from sketchmotion.io import check_writable_path

    try:
        check_writable_path(path)
    except OutputPathError as exc:
        raise fail(str(exc)) from None


def _first_line(text: str) -> str:
    lines = text.splitlines()
    return lines[0] if lines else ""
