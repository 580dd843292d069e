"""The target's side of the rig link: the reference I/O target, ``pneumatic-arc rig-target``.

- :mod:`~pneumatic_arc.rig.target.rules`: the protocol as a target keeps it (sessions, command
  validity, the watchdog's decision, the counts), no socket and no clock;
- :mod:`~pneumatic_arc.rig.target.server`: the socket and the clock (real time or lockstep);
- :mod:`~pneumatic_arc.rig.target.simulator`: the scenario's plant as a rig sees it;
- :mod:`~pneumatic_arc.rig.target.config`: its settings.
"""

from pneumatic_arc.rig.target.config import TargetConfig
from pneumatic_arc.rig.target.rules import TargetRules
from pneumatic_arc.rig.target.server import ReferenceTarget, target_process, write_stats

__all__ = ['ReferenceTarget', 'TargetConfig', 'TargetRules', 'target_process', 'write_stats']
