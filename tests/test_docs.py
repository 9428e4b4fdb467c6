"""The front page and the docs: the README fits a screen, its two commands come first, every link resolves."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_the_readme_fits_a_screen_and_opens_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert text.count("\n") <= 150
    commands = text.split("```bash\n", 1)[1].split("```", 1)[0].splitlines()
    assert commands == ['python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/python -m orchestrator run',
                        'python3 -m venv .venv && .venv/bin/pip install -e ".[test]" && .venv/bin/python -m pytest']
    assert ".venv/bin/python -m pytest" in (ROOT / ".ci" / "run").read_text()  # CI runs the README's test command


def test_every_relative_link_of_the_pages_resolves():
    missing = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not target.startswith(("http://", "https://")) and not (page.parent / target).exists():
                missing.append(f"{page.relative_to(ROOT)}: {target}")
    assert not missing, missing
