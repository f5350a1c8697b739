"""bench_speed's start-up section times trfc with its bytecode compiled, as installed."""

import os
import py_compile

from benchmarks.bench_speed import stale_bytecode


def test_stale_bytecode_finds_missing_then_changed_modules(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "a.py").write_text("X = 1\n")
    (package / "b.py").write_text("Y = 2\n")
    assert [p.name for p in stale_bytecode(package)] == ["a.py", "b.py"]  # none compiled
    for source in package.glob("*.py"):
        py_compile.compile(str(source), doraise=True)
    assert stale_bytecode(package) == []
    changed = package / "b.py"
    changed.write_text("Y = 22\n")  # a new size, as an edit after the install
    assert stale_bytecode(package) == [changed]
    py_compile.compile(str(changed), doraise=True)
    stat = changed.stat()
    os.utime(changed, (stat.st_atime, stat.st_mtime + 10))  # the same size, a later time
    assert stale_bytecode(package) == [changed]
