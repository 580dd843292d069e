"""``pneumatic-arc rig-check``: the bridge's side of the rig protocol played against any target, which
is graded rule by rule (docs/rig_check.md). ROS-free; it speaks through the project's codec
(:mod:`pneumatic_arc.rig.link.protocol`) and commands only the safe voltage unless given a range.

- :mod:`~pneumatic_arc.rig.check.catalogue`: every check, its rules, mandatory or what it needs;
- :mod:`~pneumatic_arc.rig.check.checker`: the sessions before the main one, the refusals;
- :mod:`~pneumatic_arc.rig.check.phases` and :mod:`~pneumatic_arc.rig.check.running`: the main session;
- :mod:`~pneumatic_arc.rig.check.judge`, :mod:`~pneumatic_arc.rig.check.verdicts`,
  :mod:`~pneumatic_arc.rig.check.counts`: what the target's datagrams show;
- :mod:`~pneumatic_arc.rig.check.conformance`: :func:`run_checks`, all of it in order.
"""

from pneumatic_arc.rig.check.conformance import run_checks
from pneumatic_arc.rig.check.options import CheckError, CheckOptions, parse_valve_range
from pneumatic_arc.rig.check.report import Report, Status

__all__ = ['CheckError', 'CheckOptions', 'Report', 'Status', 'parse_valve_range', 'run_checks']
