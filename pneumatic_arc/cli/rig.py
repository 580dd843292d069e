"""Commands on the rig link: ``rig-target`` (the reference I/O target) and ``rig-check`` (the conformance
checker, and the list of the bridge's backends)."""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from plant_sim.param_spec import ParameterError
from pneumatic_arc.cli.common import UserError
from pneumatic_arc.experiment import scenario

CHECK_EPILOG = """\
Mandatory checks (exit 0 needs every one of the target's mode to pass): every check without a "needs"
below. They command the safe voltage only; a datagram meant to be dropped that carries voltages carries
the safe flag too. Checks that need an option, skipped without it:
  R7 voltages         --valve-range LO:HI   commands within LO..HI V, reported back as applied
  S6 session timeout  --session-timeout-s S a silent session, which the target must end (BYE 2)
  S4 restart          --restart-command CMD CMD restarts the target mid-session; then REFUSE 5
The target must serve one session after another (X4); the reference target does with --sessions 0.
Every check with its rules: docs/rig_check.md."""


def add_rig_commands(sub: Any) -> None:
    """``rig-target`` and ``rig-check`` on the ``pneumatic-arc`` command line."""
    tgt = sub.add_parser('rig-target', help='serve the simulator behind the rig protocol (a reference I/O target)')
    tgt.add_argument('scenario', help='scenario YAML file: the plant, the period and the number of periods')
    tgt.add_argument('--listen', default='127.0.0.1:5800', metavar='HOST:PORT',
                     help='UDP address to serve (port 0: any free port; the address is printed)')
    tgt.add_argument('--mode', choices=('lockstep', 'realtime'), default='realtime')
    tgt.add_argument('--watchdog-ms', type=int, default=50, metavar='MS',
                     help='longest watchdog accepted from the bridge: no valid command for this long, safe state')
    tgt.add_argument('--max-pressure-pa', type=float, default=9.0e5,
                     help='the target\'s own hard limit on either chamber [Pa abs]: above it the valve vents')
    tgt.add_argument('--until-bye', action='store_true',
                     help='run until the bridge ends the session (WELCOME periods 0), not the scenario\'s periods')
    tgt.add_argument('--sessions', type=int, default=1, metavar='N',
                     help='serve N sessions one after the other, then exit; 0: until interrupted')
    tgt.add_argument('--session-timeout-s', type=float, default=10.0, metavar='S',
                     help='end a session whose bridge has been silent this long (at least 2 s)')
    tgt.add_argument('--seed', type=int, default=-1, help='noise seed (default: the scenario\'s)')
    tgt.add_argument('--stats', metavar='FILE', help='write each session\'s statistics here when it ends (JSON)')
    tgt.add_argument('--realtime-priority', type=int, default=0, metavar='P',
                     help='SCHED_FIFO priority of the target\'s loop (1-98, needs root), memory locked; 0: off')
    tgt.set_defaults(func=cmd_rig_target)

    chk = sub.add_parser('rig-check', help='check a rig target against the rig protocol, rule by rule',
                         epilog=CHECK_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    chk.add_argument('address', nargs='?', metavar='udp://HOST:PORT', help='the target to check')
    chk.add_argument('--mode', choices=('auto', 'realtime', 'lockstep'), default='auto',
                     help='the mode to check; auto: real time where the target runs it, else lockstep')
    chk.add_argument('--period-ns', type=int, default=1_000_000, metavar='NS', help='the period to ask for')
    chk.add_argument('--watchdog-ms', type=int, default=50, metavar='MS', help='the watchdog to ask for')
    chk.add_argument('--safe-voltage', type=float, default=5.0, metavar='V',
                     help='both valves\' safe voltage (their closed centre); the only one commanded without '
                          '--valve-range')
    chk.add_argument('--valve-range', metavar='LO:HI',
                     help='voltages the checker may command besides the safe voltage, e.g. 4.5:5.5 [V]')
    chk.add_argument('--timing-s', type=float, default=10.0, metavar='S',
                     help='real time: how long the sample stream is timed')
    chk.add_argument('--end-wait-s', type=float, default=20.0, metavar='S',
                     help='a session of N periods is run to its end when that takes at most S')
    chk.add_argument('--session-timeout-s', type=float, default=0.0, metavar='S',
                     help='wait up to S for the target to end a silent session (S6); 0: skip')
    chk.add_argument('--restart-command', metavar='CMD',
                     help='a shell command that restarts the target (S4 restart); without it, skipped')
    chk.add_argument('--json', action='store_true', help='print the report as one JSON object')
    chk.add_argument('--backends', action='store_true',
                     help='list the bridge\'s rig backends (entry points pneumatic_arc.rig_backends) and exit')
    chk.set_defaults(func=cmd_rig_check)


def cmd_rig_check(args: argparse.Namespace) -> int:
    from pneumatic_arc.rig.check import CheckError, CheckOptions, parse_valve_range, run_checks
    from pneumatic_arc.rig.link.address import resolve_address

    if args.backends:
        return list_backends()
    if not args.address:
        raise UserError('rig-check: give the target\'s address, udp://HOST:PORT (or --backends).')
    try:
        address = resolve_address(args.address)
    except ValueError as exc:
        raise UserError(f'rig-check: {exc}.') from None
    command = args.restart_command

    def restart() -> None:
        done = subprocess.run(command, shell=True, check=False, timeout=120)
        if done.returncode != 0:
            print(f'rig-check: the restart command exited {done.returncode}', file=sys.stderr)

    try:
        options = CheckOptions(address, mode=args.mode, period_ns=args.period_ns, watchdog_ms=args.watchdog_ms,
                               safe_voltage_v=args.safe_voltage,
                               valve_range=parse_valve_range(args.valve_range) if args.valve_range else None,
                               timing_s=args.timing_s, end_wait_s=args.end_wait_s,
                               session_timeout_s=args.session_timeout_s, restart=restart if command else None)
    except CheckError as exc:
        raise UserError(str(exc)) from None
    print(f'rig-check: {options.target}: {shlex.quote(args.mode)} mode, {options.period_ns} ns, watchdog '
          f'{options.watchdog_ms} ms', file=sys.stderr, flush=True)
    report = run_checks(options, progress=lambda line: print(f'  {line}', file=sys.stderr, flush=True))
    if args.json:
        print(json.dumps(report.as_dict(), indent=2))
    else:
        for result in report.ordered():
            print(result.line())
    print(report.summary(), file=sys.stderr if args.json else sys.stdout)
    return report.exit_status


def list_backends() -> int:
    from pneumatic_arc.rig.bridge.registry import backends

    for name, entry in sorted(backends().items()):
        dist = entry.dist.name if entry.dist is not None else '?'
        print(f'{name:<10} {entry.value:<50} ({dist})')
    return 0


def cmd_rig_target(args: argparse.Namespace) -> int:
    import socket

    from pneumatic_arc.rig.link.address import resolve_address
    from pneumatic_arc.rig.link.protocol import MAX_PERIODS
    from pneumatic_arc.rig.target import ReferenceTarget, TargetConfig, write_stats

    try:
        host, port = resolve_address(args.listen, any_port=True)
    except ValueError as exc:
        raise UserError(f'--listen: {exc}.') from None
    sc = scenario.load(args.scenario)
    try:  # the bridge's rules for the same limits (pneumatic_arc.rig.link.limits), before the socket opens
        config = TargetConfig(mode=args.mode, watchdog_ms=args.watchdog_ms, max_pressure_pa=args.max_pressure_pa,
                              until_bye=args.until_bye, seed=args.seed, sessions=args.sessions,
                              session_timeout_s=args.session_timeout_s)
        config.check_against(sc)
    except ParameterError as exc:
        text = str(exc)
        for option in ('watchdog_ms', 'max_pressure_pa', 'seed', 'sessions', 'session_timeout_s'):
            text = text.replace(f'rig-target: {option}', f'--{option.replace("_", "-")}')
        raise UserError(text) from None
    if sc.steps > MAX_PERIODS:
        raise UserError(f'{sc.path}: {sc.steps} periods are more than the rig protocol counts ({MAX_PERIODS}, '
                        'a 32-bit sample index): shorten duration or lower control_rate.')
    stats_path = Path(args.stats) if args.stats else None
    if stats_path is not None and not stats_path.parent.is_dir():
        raise UserError(f'--stats: the directory {stats_path.parent} does not exist.')
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    try:
        sock.bind((host, port))
    except OSError as exc:
        raise UserError(f'cannot listen on {host}:{port}: {exc.strerror}.') from None
    _realtime_set_up(args.realtime_priority)
    bound_host, bound_port = sock.getsockname()[:2]
    # the simulator first (its compiled kernels load, or compile in a clone whose cache is cold: 30 s here),
    # then "listening": a bridge that reads that line must get its WELCOME within its 5 s
    target = ReferenceTarget(sc, sock, config)
    periods = (f'periods of {sc.period_s * 1e3:g} ms until the bridge ends the session' if args.until_bye
               else f'{sc.steps} periods of {sc.period_s * 1e3:g} ms')
    print(f'rig-target: listening on udp://{bound_host}:{bound_port} ({sc.name}, {periods}, {args.mode}, '
          f'watchdog up to {args.watchdog_ms} ms)', flush=True)

    def ended(stats: dict[str, Any]) -> None:
        if stats_path is not None:
            write_stats(stats, stats_path)
        print(f"rig-target: session {stats['end']}: {stats['periods']} periods, {stats['commands_applied']} commands "
              f"applied, {stats['missed_periods']} missed, {stats['safe_state_periods']} in the safe state, "
              f"{stats['watchdog_trips']} watchdog trips, {stats['bad_datagrams']} bad datagrams", flush=True)

    try:
        stats = target.serve_sessions(ended)
    except KeyboardInterrupt:
        stats = target.finish()
        stats['end'] = 'interrupted'
        if target.rules.peer is not None or not target.served:  # a session open, or none served yet
            ended(stats)
    finally:
        sock.close()
    return {'finished': 0, 'stopped': 0, 'interrupted': 130}.get(stats['end'], 1)


def _realtime_set_up(priority: int) -> None:
    """``--realtime-priority``: SCHED_FIFO and locked memory, or a line saying what was refused."""
    if not priority:
        return
    from pneumatic_arc.realtime import RealtimeRequest, set_up
    try:
        report = set_up(RealtimeRequest(priority=priority, lock_memory=True))
    except ValueError as exc:
        raise UserError(str(exc).replace('realtime_priority =', '--realtime-priority')) from None
    for what in report.refused:
        print(f'rig-target: real-time set-up refused, carrying on without it: {what}', file=sys.stderr)
