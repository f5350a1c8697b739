"""Docs that cannot rot: the README's set-up commands and example commands work as written."""

import re
import shlex
from pathlib import Path

from trfc.cli.app import app
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _code_blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.DOTALL)


def test_readme_opens_with_the_two_setup_commands():
    first = _code_blocks("sh")[0].splitlines()
    assert [line.split("#")[0].strip() for line in first] == ["make demo", "make test"]
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"^demo: ", makefile, flags=re.MULTILINE)
    assert re.search(r"^test: ", makefile, flags=re.MULTILINE)
    assert "make test" in (ROOT / ".ci" / "run").read_text(encoding="utf-8")


def _demo_recipe():
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    recipe = re.search(r"^demo: .*\n((?:\t.*\n)+)", makefile, flags=re.MULTILINE)
    assert recipe
    return [line.strip() for line in recipe.group(1).splitlines()]


def test_demo_recipe_prints_what_the_readme_shows(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "demo-output").mkdir()
    trfc_lines = [line for line in _demo_recipe() if line.startswith("$(BIN)/trfc ")]
    assert trfc_lines
    shown = _code_blocks("text")[0]
    for line in trfc_lines:
        result = runner_invoke(shlex.split(line)[1:])
        assert result.exit_code == 0, result.stderr
        assert result.stdout == shown


def runner_invoke(args):
    return CliRunner().invoke(app, args)


EXAMPLES = [
    line.split("#")[0].strip()
    for block in _code_blocks("sh")[1:]
    for line in block.splitlines()
    if line.startswith("trfc ")
]


def test_readme_examples_run_in_order(tmp_path, monkeypatch):
    """The README's `trfc ...` lines, run one after another in one folder as a reader would."""
    assert len(EXAMPLES) >= 5
    monkeypatch.chdir(tmp_path)
    for command in EXAMPLES:
        result = runner_invoke(shlex.split(command)[1:])
        assert result.exit_code == 0, f"{command}: {result.stderr}"
