"""The readers' registry: each reader's module is imported when a log of its kind is read."""

import importlib
import subprocess
import sys

import pytest
from trfc.parsers.registry import READERS, Deferred

READER_MODULES = (
    "trfc.parsers.mcap_reader",
    "trfc.parsers.csv_reader",
    "trfc.parsers.mdf_reader",
    "trfc.parsers.can_reader",
)


def test_importing_the_registry_imports_no_reader():
    code = (
        "import sys, trfc.parsers.registry\n"
        f"print(','.join(m for m in {READER_MODULES!r} + ('mcap',) if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize("suffix", sorted(READERS))
def test_a_deferred_reader_says_what_its_class_says(suffix):
    deferred = READERS[suffix]
    assert isinstance(deferred, Deferred)
    cls = getattr(importlib.import_module(deferred.module), deferred.name)
    assert deferred.format == cls.format
    assert deferred.suffixes == cls.suffixes
    assert suffix in cls.suffixes
    assert deferred.derives == getattr(cls, "derives", False)
    assert isinstance(deferred.reader, cls)


def test_every_reader_module_is_registered():
    assert sorted({r.module for r in READERS.values()}) == sorted(READER_MODULES)
