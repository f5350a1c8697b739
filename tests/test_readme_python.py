"""The README's "From Python" section runs as written and prints what it shows."""

import contextlib
import io
import re
from pathlib import Path

README = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")


def _section():
    start = README.index("## From Python")
    end = README.index("\n## ", start + 1)
    return README[start:end]


def test_from_python_example_runs_as_written(tmp_path, monkeypatch):
    section = _section()
    (code,) = re.findall(r"```python\n(.*?)```", section, flags=re.DOTALL)
    (shown,) = re.findall(r"```text\n(.*?)```", section, flags=re.DOTALL)
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})  # noqa: S102
    assert out.getvalue() == shown
    assert (tmp_path / "paper-results" / "summary.json").is_file()
