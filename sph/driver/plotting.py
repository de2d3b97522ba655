"""matplotlib for the figures of reports and verification cases, imported on first use only."""

from __future__ import annotations

from typing import Any


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (files, no screen).

    Imported here, on first use, because matplotlib takes about a second to import and most
    callers of the modules that draw (a test, a run without a report) never draw."""
    import matplotlib  # heavy, optional until a figure is drawn (see above)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # heavy, as above
    return plt
