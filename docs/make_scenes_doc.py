"""Rewrite docs/scenes.md, the reference of every scene key, from the specs in sph/core/scene.py.

    python3 docs/make_scenes_doc.py
"""

from __future__ import annotations

from pathlib import Path

from sph.core.scene_doc import scene_reference

TARGET = Path(__file__).resolve().parent / "scenes.md"


def main() -> None:
    TARGET.write_text(scene_reference())
    print(f"wrote {TARGET}")


if __name__ == "__main__":
    main()
