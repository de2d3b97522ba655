"""The engines by name: the one place that knows both of them."""

from __future__ import annotations

from sph.core.protocol import Engine
from sph.core.scene import Scene

ENGINES = ("reference", "fast")


def make_engine(name: str, scene: Scene) -> Engine:
    """Build the named engine for a scene."""
    if name == "reference":
        from sph.reference.engine import ReferenceEngine  # lazy, like the fast engine below
        return ReferenceEngine(scene)
    if name == "fast":
        from sph.fast.engine import FastEngine  # heavy: Numba takes about a second to import
        return FastEngine(scene)
    raise ValueError(f"unknown engine {name!r}; allowed: {', '.join(ENGINES)}")
