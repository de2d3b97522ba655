"""SPH harness: weakly compressible SPH, a readable reference engine and a fast one, verified.

Scripting API (exported lazily, PEP 562: ``import sph.core.scene`` or an engine does not pull in
the run driver)::

    import sph
    scene = sph.load_scene("scenes/hydrostatic_2d.toml", {"discretisation.dx": "0.05"})
    result = sph.simulate(scene, engine="reference")
    result.diagnostics["kinetic"], result.snapshots[-1].p
    engine = sph.make_engine("fast", scene)

Layers (each imports only from those above it in this list): ``sph.core`` (schema, scene, state,
registry, engine protocol, time step) <- ``sph.reference``, ``sph.fast`` <- ``sph.driver`` (run,
watchdog, checkpoint, output, report) <- ``sph.verification``, ``sph.explain`` <- ``sph.cli``.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

_EXPORTS = {
    "Scene": "sph.core.scene", "load_scene": "sph.core.scene", "parse_scene": "sph.core.scene",
    "SceneError": "sph.core.schema", "State": "sph.core.state", "make_state": "sph.core.state",
    "Evaluation": "sph.core.protocol", "RunDiverged": "sph.core.protocol",
    "RunResult": "sph.driver.result", "Snapshot": "sph.driver.result", "simulate": "sph.driver.run",
    "resume": "sph.driver.run", "make_engine": "sph.driver.engines",
}
# modules that moved when the package was split into layers: old name -> new module
_MOVED = {"engines": "sph.driver.engines", "run": "sph.driver.run", "scene": "sph.core.scene",
          "state": "sph.core.state", "schema": "sph.core.schema", "timestep": "sph.core.timestep"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    if name in _MOVED:
        warnings.warn(f"sph.{name} has moved to {_MOVED[name]}", DeprecationWarning, stacklevel=2)
        return importlib.import_module(_MOVED[name])
    raise AttributeError(f"module 'sph' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
