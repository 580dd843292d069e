"""Every check ``rig-check`` makes, with the document's rules it grades, in the order it reports them.

A check is **mandatory** for the modes it applies to (``modes``): ``rig-check`` exits 0 only when
every mandatory check of the target's mode passes and no check fails. A check that ``needs``
something runs only when the user gives it (``--valve-range``, ``--restart-command``,
``--session-timeout-s``) and is skipped otherwise; when it runs, its failure counts.
docs/rig_check.md's table is written from :data:`CHECKS` (``python tools/docs_figures.py --only rigcheck``).
"""

from __future__ import annotations

from dataclasses import dataclass

BOTH = frozenset({'realtime', 'lockstep'})
REALTIME = frozenset({'realtime'})
LOCKSTEP = frozenset({'lockstep'})
NEEDS = {'valve-range': '--valve-range LO:HI', 'restart': '--restart-command CMD',
         'session-timeout': '--session-timeout-s S'}
"""What a check that is not mandatory needs, and the option that gives it."""


@dataclass(frozen=True)
class CheckSpec:
    """One check: its name (rule first), the rules it grades and what it does to the target."""

    name: str
    rules: str
    what: str
    modes: frozenset[str] = BOTH
    needs: str = ''

    @property
    def mandatory(self) -> bool:
        return not self.needs

    @property
    def family(self) -> str:
        """The rule family, the letter the name starts with (E, F, H, S, R, L, C, W, X, N)."""
        return self.name[0]


CHECKS: tuple[CheckSpec, ...] = (
    CheckSpec('E datagrams', 'E2-E7, F1-F9', "every datagram of the target passes the bridge's checks F1-F9, "
              'pads and text fields end in NUL bytes, sequence numbers rise'),
    CheckSpec('H7 version', 'F4, H7', 'a HELLO of protocol versions 1 and 3: REFUSE 1, session 0, version 2'),
    CheckSpec('H1 handshake', 'H1, H2', 'HELLO answered with a WELCOME of its session'),
    CheckSpec('H3 welcome', 'H3, H4', "the WELCOME's period and watchdog are the HELLO's; its voltage range lies in "
              '0..10 V and holds the safe voltage; its limit is finite'),
    CheckSpec('H6 repeated hello', 'H6, S2', 'the HELLO again: the same WELCOME with a new sequence number'),
    CheckSpec('S2 busy', 'S2', 'while a session is open, a HELLO of another session, and one of the same session '
              'from another address: REFUSE 4 carrying its session'),
    CheckSpec('S4 no such session', 'S4', 'START and COMMAND of a session never opened: REFUSE 5 carrying it; its '
              'BYE dropped'),
    CheckSpec('X3 closing', 'S5, X1, X3', "the bridge's BYE: STATS and BYE 1 three times, 10 ms apart, the same "
              'payloads with new sequence numbers'),
    CheckSpec('S3 closed session', 'S3', 'START, COMMAND and HELLO of the session just closed: dropped, no answer'),
    CheckSpec('H2 mode', 'H2', 'a HELLO of the mode the target does not run: REFUSE 3 (skipped for a target that '
              'runs both)'),
    CheckSpec('H2 period', 'H2', 'a HELLO of a period 1 ns longer: REFUSE 2 (skipped for a target that samples on '
              'it too)'),
    CheckSpec('H2 watchdog', 'H2', 'HELLOs of watchdog 0 ms and of 2^32 - 1 ms: REFUSE 6'),
    CheckSpec('H2 safe voltage', 'H2', "a HELLO whose safe voltage lies 1 V below the target's range: REFUSE 7"),
    CheckSpec('H2 order', 'H2', 'HELLOs failing two of the checks at once: refused for the first, in the order '
              'mode, period, watchdog, safe voltage'),
    CheckSpec('R1 sample 0', 'R1, L1, S7', 'START: sample 0 with time 0, status 0 (bit 3 aside), applied -1 and the '
              'safe voltages, re-sent every 50 ms with the same payload while unanswered'),
    CheckSpec('S7 start again', 'S7', 'START while running: ignored (no REFUSE, no sample 0, indices go on)'),
    CheckSpec('R5 timing', 'R4, R5', '--timing-s of samples answered at once: times at least j periods, a skipped '
              "index flagged overrun, the median period the HELLO's; period, lateness and overruns measured",
              modes=REALTIME),
    CheckSpec('R7 applied', 'R7, C1', 'every sample reports the command of the period before it: an earlier '
              'sample, never going back, with the safe voltages the checker sent'),
    CheckSpec('SAMPLE status', 'R4, R7, W1', 'status bits: none a target does not send (1, above 5), 0 never on '
              'sample 0, 5 only with 0, 4 exactly where indices were skipped'),
    CheckSpec('L2 next sample', 'L2, C6', 'lockstep: the answer to sample k brings sample k + 1 at once, time '
              '(k + 1) periods, applied k', modes=LOCKSTEP),
    CheckSpec('L3 re-send', 'L3', 'lockstep: an unanswered sample re-sent every 50 ms, the same payload',
              modes=LOCKSTEP),
    CheckSpec('L5 no watchdog', 'L5', 'lockstep: an answer later than the watchdog is taken, no safe state, no trip',
              modes=LOCKSTEP),
    CheckSpec('F1 short', 'F1, N6', 'a 15-byte datagram: not answered, not acted on'),
    CheckSpec('F2 magic', 'F2, N6', "a COMMAND starting 'PARX': not applied, not answered"),
    CheckSpec('F3 checksum', 'F3, N6', 'a COMMAND with a wrong CRC-32: not applied, not answered'),
    CheckSpec('F3 bit flips', 'F3, N6', 'COMMANDs with one bit flipped (a voltage, the flags, a pad, the header, '
              'the CRC): not applied'),
    CheckSpec('F4 version', 'F4, H7, N6', 'a COMMAND of version 3 in the session: REFUSE 1 of session 0, not applied, '
              'the session goes on'),
    CheckSpec('F5 type', 'F5, N6', 'type 9 with a valid CRC: not answered'),
    CheckSpec('F6 size', 'F6, N6', 'a COMMAND 4 bytes long with a valid CRC: not applied'),
    CheckSpec('F7 flags', 'F7, N6', 'a COMMAND with header flags 1: not applied'),
    CheckSpec('F8 codes', 'F8, N6', 'a COMMAND with flag bit 1, a BYE of reason 3, a HELLO of mode 2: not applied, '
              'the session not ended, not answered'),
    CheckSpec('F9 direction', 'F9, N6', 'a SAMPLE and a WELCOME sent to the target: not answered'),
    CheckSpec('C2 future', 'C2, N7', 'a COMMAND answering a sample not yet sent (and one before START): stale, '
              'not applied'),
    CheckSpec('C3 duplicate', 'C3, N7', 'the valid COMMAND again: stale'),
    CheckSpec('C3 older', 'C3, N7', 'a COMMAND answering an older sample than the newest valid one: not applied'),
    CheckSpec('C4 out of range', 'C4, N7', 'COMMANDs with a NaN and with a voltage 1 V beyond the range (safe flag '
              'set, so a target that takes one holds the safe state): stale'),
    CheckSpec('C3 newest', 'C1, C3, R3', 'two valid COMMANDs before a tick: the newer is the period\'s, the older '
              'never', modes=REALTIME),
    CheckSpec('C5 safe flag', 'C5', 'valid COMMANDs with the safe flag: safe state without the watchdog bit, '
              'applied -1, the safe voltages; longer than the watchdog without a trip'),
    CheckSpec('W1 watchdog', 'W1, W2, W4', 'no command: bits 0 and 5 from the first tick W after the last valid '
              'one, within W + P of it (measured from the target\'s samples), held while silent',
              modes=REALTIME),
    CheckSpec('W3 recovery', 'W3', 'after a trip, the first valid command is the next period\'s', modes=REALTIME),
    CheckSpec('R6 end', 'R6, L4, X1', 'a session of N periods: samples 0..N - 1, then STATS and BYE 0, no sample N '
              '(skipped for N = 0 and for a session longer than --end-wait-s)'),
    CheckSpec('N counts', 'N1-N8', "the target's STATS against what its samples and the checker's datagrams show: "
              'periods, commands, missed, safe-state periods, trips, bad datagrams, stale commands, overruns'),
    CheckSpec('N9 latency', 'N9', 'latency p50 and p99 given and ordered, not below the checker\'s own answer time'),
    CheckSpec('S1 session 0', 'S1', 'HELLO, START, COMMAND and BYE of session 0 (no session is 0): dropped, none '
              'answered'),
    CheckSpec('R7 voltages', 'R7', 'commands within --valve-range: each reported back as the applied voltages',
              needs='valve-range'),
    CheckSpec('S6 session timeout', 'S6, X1', 'a session the bridge goes silent in: ended by the target with STATS '
              'and BYE 2, no sooner than 2 s', needs='session-timeout'),
    CheckSpec('S4 restart', 'S4, B9', 'the target restarted mid-session: the START probe of that session gets '
              'REFUSE 5', needs='restart'),
)
BY_NAME = {spec.name: spec for spec in CHECKS}


def markdown_table() -> str:
    """The checks as docs/rig_check.md lists them."""
    rows = ['| check | rules | what rig-check does, and what passes | modes | mandatory |', '|---|---|---|---|---|']
    for spec in CHECKS:
        modes = 'both' if spec.modes == BOTH else next(iter(spec.modes))
        needs = 'yes' if spec.mandatory else f'with `{NEEDS[spec.needs]}`'
        rows.append(f'| `{spec.name}` | {spec.rules} | {spec.what} | {modes} | {needs} |')
    return '\n'.join(rows)
