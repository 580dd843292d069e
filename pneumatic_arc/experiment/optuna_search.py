"""The same tuning on Optuna (``tune --sampler cmaes|tpe``): a well-kept optimizer, resumable.

Same box (log-uniform over :func:`tuning.search_space`), same cost (:func:`tuning.evaluate`), same
scenarios, plant variants and budget as the legacy search, for both controllers alike; trial 0 is
the code's defaults. The study is driven by ask and tell in fixed-size batches: ask ``batch``
trials, evaluate them through one executor (``jobs`` worker processes or a Dask ``cluster``, see
:mod:`engine`), tell the results in trial order. So a seed, a budget and a batch size give one
answer whatever ``jobs`` is and wherever the trials ran. A candidate that
fails (non-finite cost, saturated more than half the time: cost infinity) is a failed trial, not
a crash. With ``storage`` the study is kept in an Optuna journal file: run the same command again
after an interruption and it resumes from the trials it finds (the answer then may differ from an
uninterrupted run's: the sampler's random state starts again).
"""

from __future__ import annotations

import functools
import hashlib
import math
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import engine
from pneumatic_arc.experiment.scenario import Scenario
from pneumatic_arc.experiment.tuning import COST, Goal, Trial, Work, defaults_in_box, evaluate, search_space

SAMPLERS = ('cmaes', 'tpe')


class StorageError(ValueError):
    """A ``--storage`` file that cannot keep an Optuna study; the message names it and says why."""


def open_journal(path: Path) -> Any:
    """The Optuna journal in ``path`` (a new one when the file does not exist, in a directory that
    does); StorageError in one sentence for a directory, a missing directory or a file that is not a
    journal, before any trial runs."""
    import optuna
    from optuna.storages.journal import JournalFileBackend

    if path.is_dir():
        msg = f'--storage {path} is a directory; give a file, e.g. {path / "study.log"}.'
        raise StorageError(msg)
    if not path.parent.is_dir():
        msg = f'--storage {path}: the directory {path.parent} does not exist.'
        raise StorageError(msg)
    not_journal = (f'--storage {path} is not an Optuna journal (what an earlier `tune --storage` wrote); give '
                   'a new file name to start a study there.')
    try:
        if not _journal_lines(path):  # read before Optuna appends anything to a file that is not its own
            raise StorageError(not_journal)
        return optuna.storages.JournalStorage(JournalFileBackend(str(path)))
    except (ValueError, LookupError, TypeError, AttributeError):  # not JSON, not UTF-8, not the journal's records
        raise StorageError(not_journal) from None
    except OSError as exc:
        msg = f'--storage {path}: cannot use it ({exc.strerror or exc}).'
        raise StorageError(msg) from None


def _journal_lines(path: Path) -> bool:
    """True for a file that does not exist yet, is empty, or holds Optuna journal records: JSON objects
    with an ``op_code``, one a line (the last may be cut short by a crash, if one came before it)."""
    import json

    if not path.exists():
        return True
    lines = path.read_bytes().decode('utf-8').split('\n')
    whole, last = lines[:-1], lines[-1]
    if not whole:
        return not last  # an empty file; a single unfinished line is no journal
    return all(isinstance(record := json.loads(line), dict) and 'op_code' in record for line in whole if line)
DEFAULT_BATCH = 8


def study_name(kind: str, sampler: str, seed: int, batch: int, scenarios: Sequence[Scenario],
               start: dict[str, float] | None = None, weights: Sequence[float] | None = None,
               goal: Goal = COST) -> str:
    """A name that changes with anything that changes the search: a journal holds one study per command."""
    what = '|'.join(f'{sc.name}:{sc.duration_s}:{sc.seed}:{sc.plant}' for sc in scenarios) + f'|{start}'
    if weights is not None and any(w != 1.0 for w in weights):  # unweighted: the name of before weights
        what += f'|{list(weights)}'
    if goal != COST:  # the tuner's: the name of before goals
        what += f'|{goal}'
    digest = hashlib.sha256(what.encode()).hexdigest()[:12]
    return f'pneumatic_arc-{kind}-{sampler}-seed{seed}-batch{batch}-{digest}'


def tune(kind: str, scenarios: Sequence[Scenario], cfg: config_file.ControllerConfig, *, budget: int,
         sampler: str = 'cmaes', seed: int = 0, jobs: int = 1, cluster: str | None = None,
         batch: int = DEFAULT_BATCH,
         storage: Path | None = None, progress: Callable[[int, Trial, Trial], None] | None = None,
         resumed: Callable[[int], None] | None = None, start: dict[str, float] | None = None,
         weights: Sequence[float] | None = None, goal: Goal = COST) -> list[Trial]:
    """Every finished trial in order (failed ones cost infinity); the best is ``min(trials, key=cost)``.
    ``start`` (default: the code's defaults) is trial 0 and, for CMA-ES, the search's initial mean.
    ``weights``: one per scenario, as :func:`tuning.evaluate` takes them (default all 1); ``goal``:
    what a trial's cost is (:class:`tuning.Goal`, default J on the tuning seeds)."""
    runs_weights = list(weights) if weights is not None else [1.0] * len(scenarios)
    import optuna
    from optuna.distributions import BaseDistribution, FloatDistribution
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space: dict[str, BaseDistribution] = {n: FloatDistribution(lo, hi, log=True)
                                          for n, (lo, hi) in search_space(kind, cfg).items()}
    first = defaults_in_box(kind, cfg) if start is None else start
    if sampler == 'cmaes':
        with warnings.catch_warnings():  # x0 is marked for removal in Optuna 6; pinned 5.1 has it
            warnings.simplefilter('ignore')
            chosen: Any = optuna.samplers.CmaEsSampler(seed=seed, x0=first if start is not None else None)
    else:
        chosen = optuna.samplers.TPESampler(seed=seed)
    kept = open_journal(storage) if storage is not None else None
    name = study_name(kind, sampler, seed, batch, scenarios, start, runs_weights, goal)
    study = optuna.create_study(study_name=name, storage=kept, sampler=chosen, direction='minimize',
                                load_if_exists=True)
    for stale in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(stale.number, state=TrialState.FAIL)  # asked, never told: the run that asked was stopped
    finished = (TrialState.COMPLETE, TrialState.FAIL)
    found = len(study.get_trials(deepcopy=False, states=finished))
    if found and resumed is not None:
        resumed(found)
    if not study.trials:
        study.enqueue_trial(first)  # trial 0: the code's defaults, or the start asked for
    trials = [_as_trial(done) for done in study.get_trials(deepcopy=False, states=finished)]
    with engine.executor(jobs, cluster) as run:
        while len(trials) < budget:
            asked = [study.ask(space) for _ in range(min(batch, budget - len(trials)))]
            values = [{n: float(f'{t.params[n]:.6g}') for n in space} for t in asked]
            work: list[Work] = [(kind, list(scenarios), cfg, v, runs_weights) for v in values]
            for t, v, c in zip(asked, values, run(functools.partial(evaluate, goal=goal), work), strict=True):
                if math.isfinite(c):
                    study.tell(t, c)
                else:
                    study.tell(t, state=TrialState.FAIL)
                trials.append(Trial(v, c))
                if progress is not None:
                    progress(len(trials), trials[-1], min(trials, key=lambda tr: tr.cost))
    return trials


def _as_trial(t: Any) -> Trial:
    values = {n: float(f'{v:.6g}') for n, v in t.params.items()}
    return Trial(values, float(t.value) if t.value is not None else math.inf)
