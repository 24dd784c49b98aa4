"""README.md opens with the two set-up commands, and CI runs exactly its test command."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, re.DOTALL)
    return [line for b in blocks[:2] for line in b.splitlines() if not line.startswith("#")]


def test_readme_starts_with_render_and_test_commands():
    render, test = _commands()
    scene = render.split("beamviz render ", 1)[1].split()[0]
    assert (ROOT / "scenes" / f"{scene}.toml").is_file(), f"{scene}: not a bundled scene"
    assert "setup.sh" in render
    assert "pytest" in test and "setup.sh --test" in test


def test_ci_runs_the_readme_test_command():
    _, test = _commands()
    readme_test = test.split("&&", 1)[1].strip()
    ci = (ROOT / ".ci" / "run").read_text()
    assert readme_test in ci.splitlines(), f"CI must run: {readme_test}"
