"""Every command's ``--help`` stays readable at 80 columns: short pages, a wide description column.

The help is rendered as a user sees it (Typer's Rich panels, ``COLUMNS=80``) and measured from the
rendered box: in each panel the description column starts where every row's help text starts.
"""

from __future__ import annotations

import pytest
import typer
from typer.testing import CliRunner

from sketchmotion_cli.app import app

COLUMNS = 80
MAX_HELP_LINES = 150
"""A command's whole ``--help`` at 80 columns, lines."""
MIN_DESCRIPTION_WIDTH = 30
"""The narrowest description column of any panel at 80 columns, characters."""
MAX_HELP_CHARS = 70
"""One option's help text: one short line (long explanations live in docs/)."""

ROOT = typer.main.get_command(app)
COMMANDS = ("", *sorted(ROOT.commands))  # "": the root command's own help


def render_help(name: str) -> str:
    """The plain text of ``sketchmotion [name] --help`` at :data:`COLUMNS` columns."""
    args = [name, "--help"] if name else ["--help"]
    result = CliRunner().invoke(app, args, env={"COLUMNS": str(COLUMNS), "NO_COLOR": "1"})
    assert result.exit_code == 0, result.output
    return result.output


def command_of(name: str):
    """The click command of ``sketchmotion [name]``."""
    return ROOT.commands[name] if name else ROOT


def _rows(command) -> list[tuple[set[str], str]]:
    """``(labels, help)`` of every row the help can show: options and arguments, and for a group its commands."""
    rows: list[tuple[set[str], str]] = []
    with typer.Context(command, info_name=command.name or "sketchmotion") as ctx:
        for param in command.get_params(ctx):
            labels = {*param.opts, *param.secondary_opts, param.name or "", param.metavar or ""}
            labels.add(getattr(param, "display_name_raw", None) or "")
            rows.append(({label for label in labels if label}, getattr(param, "help", None) or ""))
    for sub_name, sub in getattr(command, "commands", {}).items():
        rows.append(({sub_name}, sub.short_help or sub.help or ""))
    return rows


def _panels(text: str) -> dict[str, list[str]]:
    """Panel title -> the panel's inner lines (between its top and bottom borders)."""
    panels: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in text.splitlines():
        if line.startswith("╭"):
            title = line.strip("╭╮─ ").strip()
            current = panels.setdefault(title, [])
        elif line.startswith("╰"):
            current = None
        elif current is not None and line.startswith("│"):
            current.append(line.rstrip())
    return panels


def description_widths(command, text: str) -> dict[str, int]:
    """Panel title -> the width in characters of its description (help) column, measured in ``text``
    (the rendered help of ``command``)."""
    rows = _rows(command)
    widths: dict[str, int] = {}
    for title, lines in _panels(text).items():
        starts: set[int] | None = None
        right = max(len(line) for line in lines) - 2  # "│ " ... " │": the last content column
        for line in lines:
            content = line[2:]
            if not content[:4].strip():
                continue  # a continuation line of the row above
            label = content.lstrip(" *").split("  ")[0].strip()
            if label.endswith("…"):  # a name cut to the column: any name it begins
                matches = [help_text for labels, help_text in rows if any(lab.startswith(label[:-1]) for lab in labels)]
            else:
                matches = [help_text for labels, help_text in rows if label in labels]
            matches = [help_text for help_text in matches if help_text]
            if not label or not matches:
                continue
            word = matches[0].split()[0][:4]
            found = {index for index in range(len(line)) if line.startswith(word, index) and line[index - 2:index] == "  "}
            starts = found if starts is None else starts & found
        assert starts, f"{command.name} --help: cannot find the description column of panel {title!r}:\n{text}"
        widths[title] = right - min(starts)
    return widths


@pytest.mark.parametrize("name", COMMANDS, ids=lambda name: name or "root")
def test_help_is_readable_at_80_columns(name: str) -> None:
    text = render_help(name)
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= COLUMNS
    assert len(lines) < MAX_HELP_LINES, f"{name or 'sketchmotion'} --help is {len(lines)} lines at {COLUMNS} columns"
    widths = description_widths(command_of(name), text)
    assert widths, text
    narrow = {title: width for title, width in widths.items() if width < MIN_DESCRIPTION_WIDTH}
    assert not narrow, f"{name or 'sketchmotion'} --help: description columns under {MIN_DESCRIPTION_WIDTH} characters: {narrow}"


def test_every_option_has_a_one_line_help() -> None:
    """Long explanations live in docs/: each option's help is one short line."""
    long = []
    for name in COMMANDS[1:]:
        for labels, help_text in _rows(command_of(name)):
            if len(help_text) > MAX_HELP_CHARS or "\n" in help_text:
                long.append(f"{name} {max(labels, key=len)}: {len(help_text)} characters")
    assert not long, f"help texts over {MAX_HELP_CHARS} characters:\n" + "\n".join(long)


def test_animate_groups_its_options_in_the_order_a_user_scans() -> None:
    panels = list(_panels(render_help("animate")))
    expected = ["Arguments", "Input and output", "Method and preset", "Prior", "Guidance", "Regularisers", "Objects",
                "Run control"]
    assert [title for title in panels if title in expected] == expected, panels


@pytest.mark.parametrize("name", ["animate", "batch", "ablate", "eval", "estimate", "inspect", "normalize"])
def test_every_option_but_help_sits_in_a_named_panel(name: str) -> None:
    from sketchmotion_cli.panels import PANELS

    command = command_of(name)
    with typer.Context(command, info_name=name) as ctx:
        loose = [param.opts[0] for param in command.get_params(ctx)
                 if param.param_type_name == "option" and "--help" not in param.opts
                 and getattr(param, "rich_help_panel", None) not in PANELS]
    assert not loose, f"{name}: options outside the panels: {loose}"


def test_the_measure_sees_a_narrow_column() -> None:
    """The measure itself: a panel squeezed by a long option name and type reads as narrow."""
    squeezed = typer.Typer()

    @squeezed.command()
    def main(
        an_option_with_a_really_long_name: int = typer.Option(0, metavar="<A-VERY-LONG-METAVAR-TEXT>", help="Words " * 20),
    ) -> None:
        """A command."""

    result = CliRunner().invoke(squeezed, ["--help"], env={"COLUMNS": str(COLUMNS)})
    widths = description_widths(typer.main.get_command(squeezed), result.output)
    assert widths["Options"] < MIN_DESCRIPTION_WIDTH
