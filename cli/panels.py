"""The Rich help panels options are grouped in, in the order a user scans them.

Each command's options name their panel (``rich_help_panel=``); :class:`PanelledCommand` shows the
panels in :data:`PANELS` order whatever the order of the command's parameters, so a new option only
names its panel. Long explanations live in ``docs/`` (one guide per command family); ``--help``
keeps one short line per option (``tests/test_help.py`` measures it at 80 columns).
"""

from __future__ import annotations

from typing import Any

from typer.core import TyperArgument, TyperCommand

INPUT_OUTPUT = "Input and output"
METHOD = "Method and preset"
PRIOR = "Prior"
GUIDANCE = "Guidance"
SAMPLING = "Timesteps and sampling"
REGULARISERS = "Regularisers"
OBJECTS = "Objects"
EXECUTOR = "Executor"
EVALUATION = "Evaluation"
RUN = "Run control"

PANELS = (INPUT_OUTPUT, METHOD, PRIOR, GUIDANCE, SAMPLING, REGULARISERS, OBJECTS, EXECUTOR, EVALUATION, RUN)
"""Every panel, in the order ``--help`` shows them (after the arguments and ``--help`` itself)."""


def _rank(param: Any) -> int:
    panel = getattr(param, "rich_help_panel", None)
    return PANELS.index(panel) if panel in PANELS else -1


class PanelledCommand(TyperCommand):
    """A Typer command whose help shows its option panels in :data:`PANELS` order.

    Only the options are reordered (a stable sort by panel): the arguments keep their positions,
    so parsing is unchanged.
    """

    def get_params(self, ctx: Any) -> list[Any]:
        params = super().get_params(ctx)
        arguments = [param for param in params if isinstance(param, TyperArgument)]
        options = sorted((param for param in params if not isinstance(param, TyperArgument)), key=_rank)
        return arguments + options
