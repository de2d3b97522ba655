"""docs/guide.md cannot rot: its code runs, its outputs are what the code prints, its names exist.

Every ```python block runs, in order, in one namespace, from the repository root; a block followed
by an ```output block must print exactly that text. Every `file.py: name` the guide cites must be
defined there, every picture must exist, and every #anchor must name a heading.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import re
import subprocess
import sys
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


def pictures() -> list[str]:
    """The file names of the guide's pictures."""
    return [Path(p).name for p in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", GUIDE.read_text())]


def test_every_picture_exists_and_is_made_by_the_script():
    assert len(pictures()) >= 10
    script = (ROOT / "docs" / "make_guide_figures.py").read_text()
    for picture in pictures():
        assert (GUIDE.parent / "images" / picture).is_file(), picture
        assert picture in script, f"{picture} is not made by docs/make_guide_figures.py"


def make_figures(out: Path, *names: str) -> str:
    """Run docs/make_guide_figures.py into ``out`` as a user would; its printed figures."""
    done = subprocess.run([sys.executable, str(ROOT / "docs" / "make_guide_figures.py"), "--out", str(out), *names],
                          cwd=ROOT, capture_output=True, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"},
                          timeout=3000)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_the_quick_pictures_are_remade_with_the_numbers_the_guide_quotes(tmp_path):
    """The pictures of the lecture's method (kernel shapes, neighbours and cells, the dam break, the
    particles at 1, 7 and 8 times the dt bound) are remade by the script; the numbers the guide's text
    quotes from its output are in it."""
    printed = make_figures(tmp_path, "shapes", "neighbours", "dam_break", "dt")
    for picture in ("guide_kernel_shapes.png", "guide_neighbours.png", "guide_dam_break.png", "guide_dt.png",
                    "guide_dt_particles.png"):
        assert (tmp_path / picture).stat().st_size > 10_000, picture
    text = GUIDE.read_text()
    for quoted, shown in (("particle 164: 32 neighbours", "Particle 164 has 32 neighbours"),
                          ("hold 101 other particles of 823", "the 3 x 3 cells hold 101 other particles out of\n823"),
                          ("front x = 0.238, 0.566, 0.999", "(x = 0.999 m"),
                          ("dt = 8 x bound: t = 0.0607 s, step 14", "(step 14, t = 0.061 s)"),
                          ("lapW changes sign at q = 0.800", "0.89, 0.80, 0.69")):
        assert quoted in printed, quoted
        assert shown in text, shown


@pytest.mark.slow
def test_every_picture_is_remade_by_the_script(tmp_path):
    make_figures(tmp_path)
    for picture in pictures():
        assert (tmp_path / picture).stat().st_size > 10_000, picture


def test_the_guides_own_scenes_are_valid_and_not_shipped():
    """docs/scenes/ holds the guide's frozen copies; they load, and scenes/ (the shipped ones) has none."""
    import sph

    own = sorted((ROOT / "docs" / "scenes").glob("*.toml"))
    assert [p.name for p in own] == ["column_2d.toml", "dam_break_2d.toml"]
    for path in own:
        scene = sph.load_scene(path)
        assert scene.scene.name.startswith("guide_")
    assert not any(p.read_text().startswith("# A copy") for p in (ROOT / "scenes").glob("*.toml"))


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
