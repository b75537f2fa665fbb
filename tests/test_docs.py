"""The README and docs/ cannot drift from each other or from the CLI.

* every page of docs/ is linked from the README;
* every relative link (and picture) of the README and docs/ resolves, anchors included
  (headings slugged as GitHub and GitLab do);
* every ``sketchmotion <command> --option`` in a shell block, or in inline code that starts with
  ``sketchmotion``, names a command and options it has (read from the Typer app's click command);
* every command and every option of the CLI is named somewhere in the docs.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import typer

from sketchmotion_cli.app import app

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
PAGES = sorted((REPO / "docs").rglob("*.md"))
DOCUMENTS = [README, *PAGES]
MAX_README_LINES = 200

ROOT = typer.main.get_command(app)
SHELL_FENCES = ("bash", "sh", "shell", "console")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(([^()\s]+)(?:\s+\"[^\"]*\")?\)")
INLINE_CODE = re.compile(r"`([^`\n]+)`")
COMMAND_SEPARATORS = {"|", "||", "&&", ";"}


def _prose_and_blocks(text: str) -> tuple[list[str], list[tuple[str, list[str]]]]:
    """The lines outside code fences, and each fenced block as ``(language, lines)``."""
    prose: list[str] = []
    blocks: list[tuple[str, list[str]]] = []
    fence: str | None = None
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("```"):
            if fence is None:
                fence = stripped[3:].strip().lower()
                blocks.append((fence, []))
            else:
                fence = None
            continue
        if fence is None:
            prose.append(line)
        else:
            blocks[-1][1].append(line)
    return prose, blocks


def slug(heading: str) -> str:
    """A heading's anchor as GitHub makes it: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    """Every heading anchor of a Markdown file (a repeated heading gets ``-1``, ``-2``, …)."""
    prose, _ = _prose_and_blocks(path.read_text(encoding="utf-8"))
    seen: dict[str, int] = {}
    found: set[str] = set()
    for line in prose:
        match = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not match:
            continue
        base = slug(match.group(1))
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f"{base}-{count}")
    return found


def links(path: Path) -> list[str]:
    prose, _ = _prose_and_blocks(path.read_text(encoding="utf-8"))
    return [target for line in prose for target in LINK.findall(line)]


def _is_external(target: str) -> bool:
    return bool(re.match(r"[a-z][a-z0-9+.-]*:", target, re.IGNORECASE))


def _resolve(document: Path, target: str) -> tuple[Path, str]:
    path, _, anchor = target.partition("#")
    return ((document.parent / path).resolve() if path else document), anchor


def test_the_readme_is_a_short_front_page() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_README_LINES
    _, blocks = _prose_and_blocks(text)
    commands = [line.strip() for language, lines in blocks if language in SHELL_FENCES for line in lines]
    # the promise of its first lines: the toy demo, then the two set-up commands
    assert any(line.startswith('sketchmotion animate examples/horse.svg "moving right" --model toy') for line in commands)
    assert any(line.startswith("make install") for line in commands)
    assert any(line.startswith("make test") for line in commands)


def test_every_docs_page_is_linked_from_the_readme() -> None:
    assert PAGES, "docs/ has no pages"
    linked = {_resolve(README, target)[0] for target in links(README) if not _is_external(target)}
    missing = [str(page.relative_to(REPO)) for page in PAGES if page.resolve() not in linked]
    assert not missing, f"docs pages the README does not link: {missing}"


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: str(path.relative_to(REPO)))
def test_every_relative_link_resolves(document: Path) -> None:
    broken = []
    for target in links(document):
        if _is_external(target):
            continue
        path, anchor = _resolve(document, target)
        if not path.exists():
            broken.append(f"{target}: no such file")
        elif anchor and path.suffix == ".md" and anchor not in anchors(path):
            broken.append(f"{target}: no heading #{anchor} in {path.name}")
    assert not broken, f"{document.name}: " + "; ".join(broken)


def _tokens(text: str) -> list[str]:
    try:
        return shlex.split(text, comments=True)
    except ValueError:  # an unbalanced quote in prose-like inline code: words are enough
        return text.split()


def _command_lines(document: Path) -> list[list[str]]:
    """Token lists of every ``sketchmotion …`` command named in a shell block or inline code."""
    prose, blocks = _prose_and_blocks(document.read_text(encoding="utf-8"))
    lines: list[list[str]] = []
    for language, block in blocks:
        if language in SHELL_FENCES:
            joined = "\n".join(block).replace("\\\n", " ")
            lines += [_tokens(line) for line in joined.splitlines()]
    for line in prose:
        for code in INLINE_CODE.findall(line):
            code = code.replace("\\|", "|")
            if re.match(r"(\S*/)?sketchmotion\s", code):
                lines.append([token.strip("[](){}…,;") for token in _tokens(code.replace("|", " "))])
    commands: list[list[str]] = []
    for tokens in lines:
        segment: list[str] = []
        for token in [*tokens, ";"]:
            if token in COMMAND_SEPARATORS:
                start = next((i for i, word in enumerate(segment) if word == "sketchmotion" or word.endswith("/sketchmotion")), None)
                if start is not None:
                    commands.append(segment[start + 1:])
                segment = []
            else:
                segment.append(token)
    return commands


def _options(command) -> set[str]:
    with typer.Context(command, info_name=command.name) as ctx:
        return {opt for param in command.get_params(ctx) for opt in (*param.opts, *param.secondary_opts)}


def test_every_command_in_the_docs_exists_with_its_options() -> None:
    wrong = []
    count = 0
    for document in DOCUMENTS:
        for words in _command_lines(document):
            count += 1
            name = words[0] if words and not words[0].startswith("-") else ""
            command = ROOT.commands.get(name) if name else ROOT
            where = f"{document.relative_to(REPO)}: sketchmotion {' '.join(words)}"
            if command is None:
                wrong.append(f"{where}: no command {name!r}")
                continue
            known = _options(command)
            unknown = [word.split("=")[0] for word in words[1:] if word.startswith("-") and word.split("=")[0] not in known]
            if unknown:
                wrong.append(f"{where}: {name or 'sketchmotion'} has no {', '.join(unknown)}")
    assert count >= 20, f"only {count} sketchmotion commands found in the docs: is the parser blind?"
    assert not wrong, "\n".join(wrong)


def test_every_command_and_option_is_documented() -> None:
    text = "\n".join(path.read_text(encoding="utf-8") for path in DOCUMENTS)
    missing = []
    for name, command in ROOT.commands.items():
        if f"sketchmotion {name}" not in text:
            missing.append(f"command {name}")
        for option in sorted(_options(command) - {"-h", "--help"}):
            if option.startswith("--") and not re.search(re.escape(option) + r"(?![\w-])", text):
                missing.append(f"{name} {option}")
    assert not missing, "not named anywhere in README.md or docs/: " + ", ".join(missing)


def test_the_parser_sees_commands_and_options(tmp_path: Path) -> None:
    """The parsing itself, on a made-up page."""
    page = tmp_path / "page.md"
    text = (
        "```bash\nsketchmotion animate in.svg \"a b\" --steps 2 \\\n    --fps=4 -o x.gif  # --not-an-option\n```\n"
        "Prose with `sketchmotion estimate IN.svg [--frames 24 --vae-chunk auto\\|all]` inline.\n"
    )
    page.write_text(text, encoding="utf-8")
    commands = _command_lines(page)
    assert commands[0] == ["animate", "in.svg", "a b", "--steps", "2", "--fps=4", "-o", "x.gif"]
    assert commands[1][:4] == ["estimate", "IN.svg", "--frames", "24"] and "--vae-chunk" in commands[1]
    assert slug("Many sketches: `batch`") == "many-sketches-batch"
    assert slug("Choosing the prior: ModelScope, AnimateDiff or Wan 2.1") == "choosing-the-prior-modelscope-animatediff-or-wan-21"
