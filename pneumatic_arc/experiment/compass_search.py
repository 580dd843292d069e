"""Compass search from a parameter file's gains: the procedure's last, local stage (``tune --sampler compass``).

A pattern search (Kolda, Lewis and Torczon, *Optimization by direct search*, SIAM Review 45, 2003)
in the tuner's log space, with complete polling: from the start x (the file's searched values
clipped into the box, :func:`tuning.config_in_box`) with a step of s decades, every searched
parameter is tried at x_i - s and at x_i + s, the others held (clipped into the box, a point on
its edge not tried again; the poll's candidates all at once on the workers), and x moves to the
lowest of them where its cost is below x's. A poll without a move halves s; the search ends when
the next poll would pass the budget or after a poll without a move at the smallest step.
Deterministic (no seed), and the order of the parameters does not matter: the start and the
budget give one answer.

Where the box holds the play inverse's reversal r and its noise ratio kappa (a file inverting the
spool's play), the polls start from the best of x and a grid over that pair (every combination of
r and kappa at about half-decade steps across the box, both ends in, the others as in x; the grid's
candidates scored in one batch and counted in the budget). The two set one threshold, r + kappa s,
so one can only grow as the other shrinks: a poll of one parameter at a time, from a file with a
fixed reversal (kappa at the box's floor), never sees the joint move.

Why a stage of its own: CMA-ES steps in every parameter at once, and near a minimum on this
rugged cost (one noise seed a run) a joint step almost always costs more, even where one
parameter alone would lower it (docs/explanation/gains.md). Same cost, same box, same
budget rules as the other samplers (:func:`tuning.evaluate`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine, tuning
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.experiment.tuning import Trial, config_in_box, log_box, search_space, values_at

STEPS_DECADES = (0.2, 0.1, 0.05)
"""The step, halved after each sweep without a move: factors of 1.58, 1.26 and 1.12."""
PAIR = ('valve_play_reversal_v', 'valve_play_reversal_noise_ratio')
"""The play inverse's threshold r + kappa s: the pair gridded before the polls."""
PAIR_GRID_DECADES = 0.5
"""The grid's widest step [decades] along each of the pair (the box's width divided evenly)."""


def pair_grid(names: Sequence[str], lo: np.ndarray, hi: np.ndarray, x: np.ndarray) -> list[np.ndarray]:
    """The grid over :data:`PAIR` about ``x`` (module docstring), ``x`` itself left out; none
    where the box lacks either."""
    if not all(n in names for n in PAIR):
        return []
    i, j = (list(names).index(n) for n in PAIR)
    axes = [np.linspace(lo[k], hi[k], int(np.ceil((hi[k] - lo[k]) / PAIR_GRID_DECADES - 1e-9)) + 1) for k in (i, j)]
    points = []
    for a in axes[0]:
        for b in axes[1]:
            point = x.copy()
            point[i], point[j] = a, b
            if not np.array_equal(point, x):
                points.append(point)
    return points


def tune(kind: str, scenarios: Sequence[Scenario], cfg: config_file.ControllerConfig, *, budget: int,
         jobs: int = 1, cluster: str | None = None, weights: Sequence[float] | None = None,
         progress: Callable[[int, Trial, Trial], None] | None = None) -> list[Trial]:
    """Every trial in order, the first being ``cfg``'s gains (module docstring)."""
    runs_weights = list(weights) if weights is not None else [1.0] * len(scenarios)
    names, lo, hi = log_box(search_space(kind, cfg))
    start = config_in_box(kind, cfg)
    trials: list[Trial] = []

    with engine.executor(jobs, cluster) as run:
        def score(points: list[np.ndarray]) -> list[Trial]:
            candidates = [values_at(names, p) for p in points]
            return tuning.score(run, kind, scenarios, cfg, runs_weights, candidates, trials, progress)

        x = np.log10([start[n] for n in names])
        first = [x, *pair_grid(names, lo, hi, x)][:budget]
        scored = score(first)
        j = int(np.argmin([t.cost for t in scored]))  # the first of equal costs: x before the grid
        x, best = first[j], scored[j]
        for step in STEPS_DECADES:
            moved = True
            while moved:
                points = []
                for i in range(len(names)):
                    for sign in (-1.0, 1.0):
                        point = x.copy()
                        point[i] = min(max(x[i] + sign * step, lo[i]), hi[i])
                        if not np.array_equal(point, x):  # a step out of the box is no step
                            points.append(point)
                if len(trials) + len(points) > budget:
                    return trials
                scored = score(points)
                j = int(np.argmin([t.cost for t in scored]))
                moved = scored[j].cost < best.cost
                if moved:
                    x, best = points[j], scored[j]
    return trials
