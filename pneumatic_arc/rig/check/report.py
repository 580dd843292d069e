"""What ``rig-check`` says: PASS, FAIL or SKIP per check with its measured figure, the exit status."""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pneumatic_arc.rig.check.catalogue import BY_NAME, CHECKS, NEEDS


class Status(enum.Enum):
    PASS = 'PASS'
    FAIL = 'FAIL'
    SKIP = 'SKIP'


@dataclass(frozen=True)
class Result:
    """One check's outcome: ``figure`` what was measured, ``detail`` why it failed or was skipped."""

    name: str
    status: Status
    figure: str = ''
    detail: str = ''

    def line(self) -> str:
        text = f'{self.status.value}  {self.name:<20}'
        if self.figure:
            text += f' {self.figure}'
        if self.detail:
            text += f' ({self.detail})' if self.figure else f' {self.detail}'
        return text


@dataclass
class Report:
    """The checks of one run against one target, in :data:`~pneumatic_arc.rig.check.catalogue.CHECKS`' order."""

    address: str
    mode: str = ''
    identity: str = ''
    results: dict[str, Result] = field(default_factory=dict)
    progress: Callable[[str], None] = lambda line: None

    def add(self, name: str, status: Status, figure: str = '', detail: str = '') -> None:
        """Record a check's outcome (the first outcome of a check counts; a later FAIL replaces a PASS)."""
        if name not in BY_NAME:
            raise KeyError(name)
        old = self.results.get(name)
        if old is not None and (old.status == Status.FAIL or status != Status.FAIL):
            return
        result = Result(name, status, figure, detail)
        self.results[name] = result
        self.progress(result.line())

    def passed(self, name: str, figure: str = '') -> None:
        self.add(name, Status.PASS, figure)

    def failed(self, name: str, detail: str, figure: str = '') -> None:
        self.add(name, Status.FAIL, figure, detail)

    def skipped(self, name: str, detail: str) -> None:
        self.add(name, Status.SKIP, detail=detail)

    def judge(self, name: str, problems: list[str], figure: str = '') -> None:
        """PASS when ``problems`` is empty, else FAIL naming the first few."""
        if problems:
            more = f' (and {len(problems) - 3} more)' if len(problems) > 3 else ''
            self.failed(name, '; '.join(problems[:3]) + more, figure)
        else:
            self.passed(name, figure)

    def finish(self) -> None:
        """Every check not reached: SKIP, saying why (an option it needs, the mode, an earlier failure)."""
        for spec in CHECKS:
            if spec.name in self.results:
                continue
            if spec.needs:
                why = f'needs {NEEDS[spec.needs]}'
            elif self.mode and self.mode not in spec.modes:
                why = f'not a rule of {self.mode} mode'
            else:
                why = 'not reached: an earlier check found the target unable to go on'
            self.skipped(spec.name, why)

    def ordered(self) -> list[Result]:
        return [self.results[spec.name] for spec in CHECKS if spec.name in self.results]

    @property
    def exit_status(self) -> int:
        """0 when every mandatory check of the target's mode passed and none failed; else 1."""
        for spec in CHECKS:
            result = self.results.get(spec.name)
            if result is not None and result.status == Status.FAIL:
                return 1
            if spec.mandatory and (not self.mode or self.mode in spec.modes) and (
                    result is None or result.status != Status.PASS):
                return 1
        return 0

    def as_dict(self) -> dict[str, Any]:
        counts = {s.value.lower(): sum(r.status == s for r in self.results.values()) for s in Status}
        return {'address': self.address, 'mode': self.mode, 'identity': self.identity, **counts,
                'exit_status': self.exit_status,
                'checks': [{'name': r.name, 'rules': BY_NAME[r.name].rules, 'status': r.status.value,
                            'mandatory': BY_NAME[r.name].mandatory, 'figure': r.figure, 'detail': r.detail}
                           for r in self.ordered()]}

    def summary(self) -> str:
        d = self.as_dict()
        verdict = 'conforms' if self.exit_status == 0 else 'does not conform'
        return (f"rig-check: {self.address} ({self.identity or 'no identity'}, {self.mode or 'mode unknown'}) "
                f"{verdict}: {d['pass']} passed, {d['fail']} failed, {d['skip']} skipped")
