"""docs/guide.md cannot rot: its code runs, its outputs are what the code prints, its names exist.

Every ```python block runs, in order, in one namespace, from the repository root; a block followed
by an ```output block must print exactly that text. Every `file.py: name` the guide cites must be
defined there, every picture must exist, and every #anchor must name a heading.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
GUIDE = ROOT / "docs" / "guide.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\s*$", re.S | re.M)


def blocks(text: str) -> list[tuple[str, str]]:
    """The fenced blocks of a Markdown text as (info string, content), in order."""
    return [(m.group(1), m.group(2)) for m in FENCE.finditer(text)]


def program(text: str) -> list[tuple[str, str | None]]:
    """(code, expected output or None) for every python block, the output being the next block if it
    is an ```output block."""
    found = blocks(text)
    out = []
    for n, (info, body) in enumerate(found):
        if info == "python":
            following = found[n + 1] if n + 1 < len(found) else ("", "")
            out.append((body, following[1] if following[0] == "output" else None))
    return out


def test_the_guide_has_code_for_every_step():
    steps = ["## Step 1", "## Step 2", "## Step 3", "## Steps 4 and 5", "## Step 6"]
    text = GUIDE.read_text()
    for heading in steps:
        assert heading in text
    assert len(program(text)) >= 10


def test_every_python_block_runs_and_prints_its_output(monkeypatch):
    monkeypatch.chdir(ROOT)
    namespace: dict = {"__name__": "guide"}
    for n, (code, expected) in enumerate(program(GUIDE.read_text()), start=1):
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(code, f"docs/guide.md, python block {n}", "exec"), namespace)  # noqa: S102
        if expected is not None:
            got = [line.rstrip() for line in printed.getvalue().rstrip("\n").splitlines()]
            want = [line.rstrip() for line in expected.rstrip("\n").splitlines()]
            assert got == want, f"python block {n}: printed output differs from the guide's output block"


def cited_names(text: str) -> list[tuple[str, str]]:
    """`reference/forces.py: pressure_lecture`-style citations: (file, dotted name)."""
    return re.findall(r"`((?:reference|sph|fast|verification)/[\w/]+\.py):\s*([\w.]+)`", text)


def test_every_cited_function_exists():
    cited = cited_names(GUIDE.read_text())
    assert len(cited) >= 15
    for file, name in cited:
        assert (ROOT / file).is_file(), file
        module = file[:-3].replace("/", ".")
        obj = importlib.import_module(module if module.startswith("sph.") else "sph." + module)
        for part in name.split("."):
            assert hasattr(obj, part), f"{file} has no {name}"
            obj = getattr(obj, part)


def test_every_picture_exists_and_is_made_by_the_script():
    text = GUIDE.read_text()
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert pictures
    script = (ROOT / "docs" / "make_guide_figures.py").read_text()
    for picture in pictures:
        assert (GUIDE.parent / picture).is_file(), picture
        assert Path(picture).name in script, f"{picture} is not made by docs/make_guide_figures.py"


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def test_every_anchor_names_a_heading():
    text = GUIDE.read_text()
    without_code = FENCE.sub("", text)
    headings = {slug(h) for h in re.findall(r"^#+ (.+)$", without_code, re.M)}
    for anchor in re.findall(r"\]\(#([^)]+)\)", text):
        assert anchor in headings, anchor


@pytest.mark.parametrize("link", ["docs/guide.md"])
def test_the_readme_links_the_guide(link):
    assert link in (ROOT / "README.md").read_text()
