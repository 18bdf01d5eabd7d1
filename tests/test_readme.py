"""The README stays honest: its option table is generated from the commands."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_option_table_is_current():
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "options_table.py"), "--check",
                        str(ROOT / "README.md")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_readme_commands_exist():
    text = (ROOT / "README.md").read_text()
    assert "pip install . && ssaopost apply samples/fence.exr -o out.exr --debug-dir debug/" in text
    assert "pip install '.[test]' && python -m pytest" in text
    assert (ROOT / "samples" / "fence.exr").exists()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pip install '.[test]' && python -m pytest" in ci
