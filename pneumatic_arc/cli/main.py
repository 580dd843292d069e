"""``pneumatic-arc``: the command line (every subcommand and its options) and ``main``.

Errors a user can cause (a scenario file, a parameter, a path) print one sentence and exit 2."""

from __future__ import annotations

import argparse
import sys

from pneumatic_arc import __version__
from pneumatic_arc.cli.common import USER_ERRORS, UserError, add_controller_options
from pneumatic_arc.cli.graph import cmd_bag_repair, cmd_evaluate, cmd_experiment, cmd_replay
from pneumatic_arc.cli.identify import cmd_identify, cmd_identify_thermal
from pneumatic_arc.cli.in_process import cmd_demo, cmd_simulate, cmd_sweep, cmd_tune
from pneumatic_arc.cli.rig import add_rig_commands
from pneumatic_arc.control import registry
from pneumatic_arc.experiment import runner

SHIPPED_IN = "in the package's config directory: config/ of a checkout, share/pneumatic_arc/config/ of an install"
SHIPPED = f'shipped <controller>.yaml {SHIPPED_IN}'
"""Where a default parameter file is, as the help says it."""
CLUSTER_HELP = ('run on Dask instead of --jobs: local:N starts N worker processes here; tcp://HOST:PORT '
                'uses a running `dask scheduler` whose workers were started from this project (same results)')


def build_parser() -> argparse.ArgumentParser:
    from plant_sim.params import PlantParams

    rig = PlantParams()  # the rig's defaults, for options that describe a rig
    parser = argparse.ArgumentParser(prog='pneumatic-arc', description=__doc__)
    parser.add_argument('--version', action='version', version=f'pneumatic_arc {__version__}')
    sub = parser.add_subparsers(dest='command', required=True)

    sim = sub.add_parser('simulate', help='run one scenario in process and print its metrics')
    sim.add_argument('scenario', help='scenario YAML file')
    add_controller_options(sim)
    sim.add_argument('--seed', type=int, help='noise seed (default: the scenario\'s)')
    sim.add_argument('--out', help='directory for the time series (CSV) and metrics (JSON)')
    sim.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    sim.add_argument('--config', help=f"valve B's controller's parameter file (default: its {SHIPPED})")
    sim.add_argument('--area-map', help=f'valve area map (default: valve_area_map.yaml {SHIPPED_IN})')
    sim.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                     help="override one parameter of valve B's controller (repeatable)")
    sim.add_argument('--set-motion', action='append', default=[], metavar='NAME=VALUE',
                     help="override one parameter of valve A's controller (repeatable)")
    sim.set_defaults(func=cmd_simulate)

    tune = sub.add_parser('tune', help='search controller gains (same procedure for ARC and PID)')
    tune.add_argument('scenario', nargs='+', help='scenario YAML files to tune on')
    add_controller_options(tune, motion=False)
    tune.add_argument('--budget', type=int, required=True, help='number of candidates evaluated')
    tune.add_argument('--seed', type=int, default=0, help='seed of the search')
    tune.add_argument('--jobs', type=int, default=2, help='parallel worker processes')
    tune.add_argument('--cluster', metavar='local:N|tcp://HOST:PORT', help=CLUSTER_HELP)
    tune.add_argument('--config', help=f'parameter file to update (default: the controller\'s {SHIPPED})')
    tune.add_argument('--dry-run', action='store_true', help='print the best gains, write nothing')
    tune.add_argument('--sampler', choices=('cmaes', 'tpe', 'legacy', 'compass'), default='cmaes',
                      help='cmaes, tpe: Optuna; legacy: the earlier shrinking-Gaussian search, whose batch '
                           'is --jobs; compass: a compass search about the gains in --config (needs '
                           '--from-config; the last stage of the shipped gains\' procedure)')
    tune.add_argument('--batch', type=int, default=8,
                      help='Optuna: trials asked and told together (the answer depends on it, not on --jobs)')
    tune.add_argument('--from-config', action='store_true',
                      help='start from the gains in --config instead of the code defaults (Optuna: trial 0 '
                           'and the CMA-ES mean; compass: its start)')
    tune.add_argument('--storage', metavar='FILE',
                      help='Optuna: keep the study in this journal file; the same command resumes it')
    tune.add_argument('--plant-variant', action='append', metavar='KEY=VALUE[,KEY=VALUE]',
                      help='also score every scenario on its plant with these changes (repeatable), '
                           'e.g. valve_area_scale=0.75: the cost averages over all of them')
    tune.add_argument('--weight', action='append', metavar='FILE=W',
                      help='count the run of this scenario file on its own plant W times in the cost '
                           '(repeatable; every other run counts once), e.g. config/scenarios/step_moving.yaml=6.5')
    tune.set_defaults(func=cmd_tune)

    ident = sub.add_parser('identify-valve', help='fit the valve area map A_e(u) from a simulated flow sweep')
    ident.add_argument('--scenario', help='take the plant from this scenario (default: plant defaults)')
    ident.add_argument('--points', type=int, default=201, help='voltages in the sweep over 0..10 V')
    ident.add_argument('--seed', type=int, default=0, help='seed of the flow meter noise')
    ident.add_argument('--out', help='map file to write (default: config/valve_area_map.yaml)')
    ident.add_argument('--from-csv', help='measured sweep of a real valve: voltage_v,charging_flow_kg_s,'
                                          'discharging_flow_kg_s')
    ident.add_argument('--test-pressure-pa', type=float, default=rig.supply_pressure_pa,
                       help='with --from-csv: upstream pressure of the sweep [Pa abs]')
    ident.add_argument('--ambient-pressure-pa', type=float, default=rig.ambient_pressure_pa,
                       help='with --from-csv: downstream (exhaust) pressure [Pa abs]')
    ident.add_argument('--temperature-k', type=float, default=rig.ambient_temperature_k,
                       help='with --from-csv: upstream temperature [K]')
    ident.add_argument('--save-sweep', help='write the simulated sweep as CSV (the --from-csv format)')
    ident.add_argument('--play-csv', help="measured play test of a real valve (the spool's hysteresis): "
                                          'voltage_v,charging_flow_up_kg_s,charging_flow_down_kg_s')
    ident.add_argument('--save-play', help='write the simulated play test as CSV (the --play-csv format)')
    ident.add_argument('--plot', help='PNG of the measured areas and the fitted map')
    ident.set_defaults(func=cmd_identify)

    therm = sub.add_parser('identify-thermal',
                           help='fit the polytropic factors a_in, a_out of Eq. (1) from simulated chamber tests')
    therm.add_argument('--scenario', help='take the plant from this scenario (default: plant defaults)')
    therm.add_argument('--low-pa', type=float, default=2.0e5, help='lower test pressure [Pa abs]')
    therm.add_argument('--high-pa', type=float, default=4.0e5, help='upper test pressure [Pa abs]')
    therm.add_argument('--charging-voltages', default='5.5 5.8 6.5', help='valve B voltages of the charging tests')
    therm.add_argument('--discharging-voltages', default='4.5 4.2 3.5',
                       help='valve B voltages of the discharging tests')
    therm.add_argument('--seed', type=int, default=0, help='seed of the sensor and flow meter noise')
    therm.add_argument('--out', help='file to write (default: config/flow_model.yaml)')
    therm.add_argument('--plot', help='PNG of pressure change against delivered mass with the fits')
    therm.add_argument('--from-csv', nargs='+', metavar='CSV',
                       help='chamber tests measured on a rig instead: time_s,pressure_pa,delivered_mass_kg')
    therm.add_argument('--volume-m3', type=float, help='with --from-csv: chamber volume of the tests [m^3]')
    therm.add_argument('--temperature-k', type=float, default=rig.ambient_temperature_k,
                       help='with --from-csv: supply temperature T_s [K]')
    therm.add_argument('--save-tests', metavar='DIR', help='write the simulated tests as CSV (the --from-csv format)')
    therm.set_defaults(func=cmd_identify_thermal)

    exp = sub.add_parser('experiment', help='run a session through the node graph, record it, evaluate the bag')
    exp.add_argument('scenario', help='scenario YAML file')
    add_controller_options(exp)
    exp.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    exp.add_argument('--compose', action='store_true', help='all nodes in one process (faster, same result)')
    exp.add_argument('--no-intra-process', action='store_true',
                     help='with --compose: the per-period topics through the middleware, not handed over '
                          'in the process')
    exp.add_argument('--bag', help='bag directory to create (default: bags/<scenario>_<controller>_<time>)')
    exp.add_argument('--config', help=f"valve B's controller's parameter file (default: its {SHIPPED})")
    exp.add_argument('--json', action='store_true', help='print the metrics as one JSON object')
    exp.add_argument('--quiet', action='store_true', help='hide the nodes\' log output')
    exp.add_argument('--respawn-controller', action='store_true',
                     help='start the controller node again if it dies (it resumes from its parameters)')
    exp.add_argument('--realtime-priority', type=int, default=0, metavar='P',
                     help='SCHED_FIFO priority P for the rig side and the control chain (the recorder stays below '
                          'them); 0: the default scheduler')
    exp.add_argument('--lock-memory', action='store_true', help='mlockall every node process')
    exp.add_argument('--bridge-param', action='append', default=[], metavar='NAME=VALUE',
                     help='a parameter of the bridge (plant_node), e.g. max_pressure_b_pa=500000; repeatable')
    exp.add_argument('--rig', metavar='udp://HOST:PORT',
                     help='run a rig through its I/O target (docs/rig_protocol.md) instead of the simulator; with '
                          '--backend, where that backend\'s rig is (its rig_address)')
    exp.add_argument('--backend', metavar='NAME',
                     help='the bridge\'s rig backend, one installed as a plug-in (rig-check --backends); default: '
                          'udp with --rig, else sim')
    exp.set_defaults(func=cmd_experiment)

    ev = sub.add_parser('evaluate', help='metrics of recorded session bags (no ROS needed)')
    ev.add_argument('bag', nargs='+', help='bag directories')
    ev.add_argument('--json', action='store_true', help='one JSON object per bag, one per line (JSON Lines)')
    ev.add_argument('--plots', help='directory for the PNG figures (seed Fig. 4-9, ARC estimates, innovation)')
    ev.add_argument('--report', help='Markdown report with the table and the figures')
    ev.set_defaults(func=cmd_evaluate)

    rep = sub.add_parser('replay', help='re-run the Kalman filter and the controller on a bag\'s recorded inputs')
    rep.add_argument('bag', help='bag directory')
    rep.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                     help="change one parameter of the Kalman filter or valve B's controller (repeatable)")
    rep.add_argument('--set-motion', action='append', default=[], metavar='NAME=VALUE',
                     help="change one parameter of valve A's closed-loop controller (repeatable)")
    rep.add_argument('--out', help='directory for the replayed series (CSV)')
    rep.set_defaults(func=cmd_replay)

    sw = sub.add_parser('sweep', help='controllers over many plants drawn around the scenario\'s (ARC and PID by '
                                      'default)')
    sw.add_argument('scenario', nargs='+',
                    help='scenario YAML file(s): several are a family of references run on the same drawn plants')
    sw.add_argument('--controller', nargs='+', choices=registry.names('b'),
                    metavar='NAME', help="valve B's controller(s), each run with every --motion (default: all "
                                         'of them)')
    sw.add_argument('--motion', nargs='+', choices=registry.names('a'),
                    metavar='NAME', help="valve A's controller(s), the carriage's motion: a closed-loop one adds "
                                         f'the true position errors (default: {runner.DEFAULT_MOTION})')
    sw.add_argument('--variants', type=int, required=True, help='number of plants to draw')
    sw.add_argument('--jobs', type=int, default=2, help='parallel worker processes')
    sw.add_argument('--cluster', metavar='local:N|tcp://HOST:PORT', help=CLUSTER_HELP)
    sw.add_argument('--seed', type=int, default=0, help='seed of the draw')
    sw.add_argument('--plot', help='histogram PNG of the true peak and mean errors (and the position\'s)')
    sw.add_argument('--json', action='store_true',
                    help='print the statistics and every run as JSON (the table goes to stderr)')
    sw.set_defaults(func=cmd_sweep)

    bag = sub.add_parser('bag', help='bag maintenance')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    rep_bag = bag_sub.add_parser('repair', help='rebuild index and metadata of a bag a crash left incomplete, or the '
                                               'metadata.yaml it lost (never of a bag being recorded)')
    rep_bag.add_argument('bag', help='bag directory, or a file in it')
    rep_bag.set_defaults(func=cmd_bag_repair)

    add_rig_commands(sub)

    demo = sub.add_parser('demo', help='the reference scenarios with ARC and PID, beside the seed\'s results')
    demo.add_argument('--bags', default='bags', help='where the four bags go (default: bags/)')
    demo.add_argument('--compose', action='store_true', help='all nodes of a session in one process')
    demo.add_argument('--in-process', action='store_true', help='skip ROS: run the core loop in this process')
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (UserError, *USER_ERRORS) as exc:
        print(f'pneumatic-arc: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('pneumatic-arc: interrupted', file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (`... | head`): stop quietly, as a Unix tool does
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == '__main__':
    raise SystemExit(main())
