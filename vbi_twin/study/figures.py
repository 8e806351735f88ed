"""
Draw the figures of several studies, on a local process pool when there are several jobs.

The figures of one study do not depend on another's, and each is drawn by the same code in
whichever process draws it (matplotlib's Agg renderer, no pyplot state), so the PNG files
are the same byte for byte whether the studies are drawn one after the other or side by side.
"""

from __future__ import annotations

import concurrent.futures
from pathlib import Path
from typing import Dict, List, Sequence

from vbi_twin.study.runner import _fork_context, StudyRun

#: Relative drawing cost of a study's figures (the order in which the pool takes them).
_COST = {'settlement': 5, 'soil-modulus': 4, 'shear-stiffness': 3, 'slab-length': 3}


def draw_study(run: StudyRun, out: Path) -> List[Path]:
    """Draw the figures of one study into ``out``; return their paths."""
    from vbi_twin.study import plots
    return plots.plot_study(run, out)


_draw = draw_study


def draw_figures(runs: Sequence[StudyRun], out: Path, jobs: int = 1) -> Dict[str, List[Path]]:
    """
    Draw every figure of ``runs`` into ``out``; return the paths per study name.

    With ``jobs > 1`` and several studies, up to ``jobs`` forked processes draw them, the
    most expensive studies first.
    """
    if jobs <= 1 or len(runs) <= 1:
        return {r.plan.spec.name: _draw(r, out) for r in runs}
    from vbi_twin.study import plots  # noqa: F401  (imported once, before the fork)
    order = sorted(runs, key=lambda r: -_COST.get(r.plan.spec.name, 1))
    with concurrent.futures.ProcessPoolExecutor(max_workers=min(jobs, len(runs)),
                                                mp_context=_fork_context()) as ex:
        futs = {r.plan.spec.name: ex.submit(_draw, r, out) for r in order}
        return {r.plan.spec.name: futs[r.plan.spec.name].result() for r in runs}
