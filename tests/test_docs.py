"""The documentation agrees with the code.

- ``docs/cli.md`` has one section per subcommand, headed ``## `varplan NAME```;
  every ``--flag`` a section mentions exists in that subcommand's real parser
  (:func:`varplan_pin.cli.build_parser`, in process), and every flag of the
  parser is mentioned in its section. A flag written right after another
  subcommand's name (``plan --out`` in the section of ``show``) belongs to
  that subcommand and is checked against its parser instead.
- ``README.md`` stays a short quickstart (at most 250 lines) and carries no
  history: no commit hashes next to the word "commit".
- The Python code blocks of the pages in :data:`RUNNABLE_DOCS` run as
  written, in order, in one namespace, in an empty working folder.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from varplan_pin.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
CLI_DOC = ROOT / "docs" / "cli.md"
README = ROOT / "README.md"
README_MAX_LINES = 250

SECTION = re.compile(r"^## `varplan ([a-z][a-z0-9-]*)`[ \t]*$", re.MULTILINE)
# A long option, with the word before it (a subcommand's name, for references).
FLAG = re.compile(r"(?:([a-z][a-z0-9-]*)\s+)?(?<![\w-])(--[a-z][a-z0-9-]*)")
# Subcommands documented ahead of their implementation (expected failures
# until they land; remove a name once its subcommand exists).
PENDING: set[str] = set()


def documented_flags(commands: set[str]) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """Flags in docs/cli.md: ``({section: its own flags}, {command: flags referenced})``.

    A flag preceded by the name of one of ``commands`` other than its section's
    is a reference to that command's flag, not one of the section's own.
    """
    parts = SECTION.split(CLI_DOC.read_text())
    own: dict[str, set[str]] = {}
    referenced: dict[str, set[str]] = {}
    for name, body in zip(parts[1::2], parts[2::2], strict=True):
        own[name] = set()
        for before, flag in FLAG.findall(body):
            if before in commands and before != name:
                referenced.setdefault(before, set()).add(flag)
            else:
                own[name].add(flag)
    return own, referenced


def parser_flags() -> dict[str, set[str]]:
    """``{subcommand: its long options}`` from the real parser (``--help`` excluded)."""
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return {
        name: {
            option
            for action in subparser._actions
            for option in action.option_strings
            if option.startswith("--") and option != "--help"
        }
        for name, subparser in sub.choices.items()
    }


REAL = parser_flags()
DOCUMENTED, REFERENCED = documented_flags(set(REAL))


def test_cli_doc_has_sections():
    assert DOCUMENTED, f"no '## `varplan NAME`' sections found in {CLI_DOC}"


@pytest.mark.parametrize("command", sorted(REAL))
def test_every_subcommand_is_documented(command):
    assert command in DOCUMENTED, f"`varplan {command}` has no section in docs/cli.md"


@pytest.mark.parametrize("command", sorted(DOCUMENTED))
def test_documented_subcommand_exists(command):
    if command not in REAL and command in PENDING:
        pytest.xfail(f"`varplan {command}` is documented but not implemented yet")
    assert command in REAL, f"docs/cli.md documents `varplan {command}`, which does not exist"


@pytest.mark.parametrize("command", sorted(set(DOCUMENTED) & set(REAL)))
def test_documented_flags_parse(command):
    unknown = DOCUMENTED[command] - REAL[command]
    assert not unknown, f"docs/cli.md lists flags `varplan {command}` does not have: {unknown}"


@pytest.mark.parametrize("command", sorted(REFERENCED))
def test_referenced_flags_parse(command):
    unknown = REFERENCED[command] - REAL[command]
    assert not unknown, f"docs/cli.md refers to flags `varplan {command}` does not have: {unknown}"


@pytest.mark.parametrize("command", sorted(set(DOCUMENTED) & set(REAL)))
def test_real_flags_documented(command):
    missing = REAL[command] - DOCUMENTED[command]
    assert not missing, f"flags of `varplan {command}` missing from docs/cli.md: {missing}"


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


HEX_WORD = re.compile(r"^[0-9a-f]{7,40}$")
WINDOW = 3  # words either side of "commit"


def commit_like_words(text: str) -> list[str]:
    """Hex words of 7-40 characters with a digit, near a word starting with "commit"."""
    words = [w.strip("`'\"()[]{},.;:!?*").lower() for w in text.split()]
    found = []
    for i, word in enumerate(words):
        if word.startswith("commit"):
            for near in words[max(0, i - WINDOW) : i + WINDOW + 1]:
                if HEX_WORD.match(near) and any(c.isdigit() for c in near):
                    found.append(near)
    return found


def test_commit_like_words_are_detected():
    assert commit_like_words("measured at commit `576a574` on") == ["576a574"]
    assert commit_like_words("commits carry their history here, and 1234567 is a count") == []
    assert commit_like_words("the committed decade") == []


def test_readme_has_no_commit_hashes():
    found = commit_like_words(README.read_text())
    assert not found, f"README.md names commits {found}; history belongs in commit messages"


# Pages whose ```python blocks are a worked example, run as written.
RUNNABLE_DOCS = ["viz.md"]
PYTHON_BLOCK = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)


def _stop_meshcat_servers(namespace: dict) -> None:
    """End the meshcat servers a page's code started (``viz.show``)."""
    for value in namespace.values():
        server = getattr(getattr(value, "window", None), "server_proc", None)
        if server is not None:
            server.kill()
            server.wait(timeout=10)


@pytest.mark.parametrize("page", RUNNABLE_DOCS)
def test_doc_code_blocks_run(page, tmp_path, monkeypatch):
    blocks = PYTHON_BLOCK.findall((ROOT / "docs" / page).read_text())
    assert blocks, f"docs/{page} has no ```python blocks"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": f"docs.{page}"}
    try:
        for i, block in enumerate(blocks):
            exec(compile(block, f"docs/{page} block {i + 1}", "exec"), namespace)
    finally:
        _stop_meshcat_servers(namespace)
    if page == "viz.md":  # the pages it writes
        for name in ("ur10.html", "ur10_goal.html", "baxter.html"):
            assert (tmp_path / name).stat().st_size > 500_000, name
        assert namespace["result"].found and namespace["baxter_result"].found
