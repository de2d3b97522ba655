"""A pairwise covering design: few configurations in which every two factors meet in every
combination of their levels that is allowed (greedy, deterministic; Cohen et al. 1997, AETG).

The engines' cross-check sweeps the remedy flags this way: every pair of choices is put through
both engines, without the full product's cost (verification/cases/crosscheck.py).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any


def _pairs(row: dict[str, Any], names: Sequence[str]) -> set[tuple]:
    return {(a, row[a], b, row[b]) for a, b in itertools.combinations(names, 2)}


def pairwise(factors: Mapping[str, Sequence[Any]], allowed: Callable[[dict[str, Any]], bool] = lambda row: True
             ) -> list[dict[str, Any]]:
    """Rows (factor -> level) covering every allowed pair of levels of every two factors.

    A pair counts as allowed when some allowed full row holds it. Each new row is the allowed row
    of the full product that covers most pairs not yet covered (first such in product order)."""
    names = list(factors)
    candidates = [row for row in (dict(zip(names, levels)) for levels in itertools.product(*factors.values()))
                  if allowed(row)]
    if not candidates:
        raise ValueError("no allowed configuration: the constraint refuses every row")
    missing = set().union(*(_pairs(row, names) for row in candidates))
    rows = []
    while missing:
        best = max(candidates, key=lambda row: len(_pairs(row, names) & missing))
        rows.append(best)
        missing -= _pairs(best, names)
    return rows


def covered(rows: Sequence[dict[str, Any]], factors: Mapping[str, Sequence[Any]],
            allowed: Callable[[dict[str, Any]], bool] = lambda row: True) -> bool:
    """Whether ``rows`` cover every allowed pair (the check of ``pairwise``'s promise)."""
    names = list(factors)
    need = set().union(*(_pairs(dict(zip(names, levels)), names) for levels in itertools.product(*factors.values())
                         if allowed(dict(zip(names, levels)))))
    have = set().union(*(_pairs(row, names) for row in rows)) if rows else set()
    return need <= have
