"""The project's tools keep up with the code they work on."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1] / "tools"


def test_every_mutant_still_applies_to_the_sources(tmp_path):
    """Each misreading in tools/mutants.py matches its text the stated number of times, so
    a refactor of a law cannot quietly leave it out of mutation testing."""
    run = subprocess.run([sys.executable, str(TOOLS / "mutants.py"), "--check",
                          "--scratch", str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stdout.strip().endswith("mutants apply")
