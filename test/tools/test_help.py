"""Every console script's --help: exit 0, and plain text (no reST roles or double backquotes,
which the docstrings it comes from use for Sphinx)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent
SETUP = Path(__file__).resolve().parents[2] / "setup.py"
SCRIPTS = re.findall(r'"([\w-]+) = stepclimb_ros\.', SETUP.read_text())
MARKUP = re.compile(r"``|:(class|func|meth|mod|attr|data|exc|ref):`")


def test_every_console_script_is_found() -> None:
    assert len(SCRIPTS) == 10 and "reference_node" in SCRIPTS


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_is_plain_text(script) -> None:
    completed = subprocess.run([str(BIN / script), "--help"], capture_output=True, text=True, timeout=60)
    assert completed.returncode == 0, completed.stderr
    found = MARKUP.search(completed.stdout)
    assert found is None, (
        f"{script} --help shows {found.group(0)!r}: "
        f"...{completed.stdout[max(0, found.start() - 60) : found.end() + 60]}..."
    )
