"""Commands that identify the rig's models: the valve area map and the thermal factors."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

import numpy as np

from pneumatic_arc.cli.common import UserError, output_file
from pneumatic_arc.experiment import config as config_file
from pneumatic_arc.experiment import scenario


def cmd_identify(args: argparse.Namespace) -> int:
    from plant_sim.flow_bench import play_test, sweep
    from plant_sim.params import PlantParams
    from pneumatic_arc.control import identification
    from pneumatic_arc.control.flow_model import FlowModelParams
    from pneumatic_arc.control.identification import fit_from_sweep

    out = output_file(args.out, config_file.DEFAULT_AREA_MAP, '--out')
    play: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    if args.play_csv:
        play = identification.read_play_csv(Path(args.play_csv))
    if args.from_csv:
        u, q_in, q_out = identification.read_sweep_csv(Path(args.from_csv))
        p_test, p_amb, temp = args.test_pressure_pa, args.ambient_pressure_pa, args.temperature_k
        origin = f'Flow sweep measured on a rig ({args.from_csv}) at {p_test:.0f} Pa upstream'
    else:
        plant = scenario.load(args.scenario).plant if args.scenario else PlantParams()
        data = sweep(plant, np.round(np.linspace(0.0, 10.0, args.points), 6), rng=np.random.default_rng(args.seed))
        u, q_in, q_out = data.voltage_v, data.charging_flow_kg_s, data.discharging_flow_kg_s
        p_test, p_amb, temp = data.test_pressure_pa, data.ambient_pressure_pa, data.temperature_k
        origin = f'Flow sweep of the simulated valve at {p_test:.0f} Pa upstream, seed {args.seed}'
        if args.save_sweep:
            identification.write_sweep_csv(Path(args.save_sweep), u, q_in, q_out)
        if play is None:  # its own generator (seed + 1): the sweep's draws and so the map stay as they were
            test = play_test(plant, np.round(np.arange(5.0, 10.0 + 1e-9, 0.02), 6),
                             rng=np.random.default_rng(args.seed + 1))
            play = test.voltage_v, test.flow_up_kg_s, test.flow_down_kg_s
            if args.save_play:
                identification.write_play_csv(Path(args.save_play), *play)
    spool_play_v = None
    if play is not None:
        try:
            spool_play_v = max(0.0, identification.play_width(*play))
        except ValueError as exc:
            raise UserError(f"{args.play_csv or 'the play test'}: {exc}") from None
    amap = fit_from_sweep(u, q_in, q_out, test_pressure_pa=p_test, ambient_pressure_pa=p_amb, temperature_k=temp,
                          model=FlowModelParams())
    command = 'pneumatic-arc identify-valve ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
    amap.save(out, f'Effective throttling area A_e(u) per flow path (seed Fig. 2), fitted off line.\n'
                   f'Produced by: {command.strip()}\n'
                   f'{origin}, {len(u)} voltages.'
                   + ('' if spool_play_v is None else f'\nSpool play from a sweep up and down of the charging path '
                                                     f'({args.play_csv or "simulated"}).'),
              spool_play_v=spool_play_v)
    if args.plot:
        from pneumatic_arc.control.flow_model import path_gain
        from pneumatic_arc.evaluation.figures import area_map_figure

        gain, _ = path_gain(p_test, p_amb, temp, FlowModelParams())
        area_map_figure(u, q_in / gain, q_out / gain, amap, Path(args.plot))
        print(f'fit plotted to {args.plot}')
    print(f'wrote {out}: {len(u)} points, A_in(10 V) = {amap.charging_area_m2[-1]:.3e} m^2, '
          f'A_out(0 V) = {amap.discharging_area_m2[0]:.3e} m^2')
    if spool_play_v is None:
        print('spool play not measured (no --play-csv): valve_hysteresis_v of the controllers stays as set')
    else:
        print(f'spool play {spool_play_v:.4f} V: set valve_hysteresis_v of arc_node and pid_node to it '
              f'(config/arc.yaml, config/pid.yaml)')
    return 0


def cmd_identify_thermal(args: argparse.Namespace) -> int:
    from plant_sim.chamber_bench import ChamberTest, run_test
    from plant_sim.params import PlantParams
    from pneumatic_arc.control import thermal_identification as thermal

    out = output_file(args.out, config_file.DEFAULT_FLOW_MODEL, '--out')
    tests: list[tuple[str, ChamberTest]] = []
    if args.from_csv:
        if args.volume_m3 is None or not args.volume_m3 > 0.0:
            msg = '--from-csv needs --volume-m3, the chamber volume of the tests [m^3], > 0.'
            raise UserError(msg)
        for name in args.from_csv:
            test = thermal.read_test_csv(Path(name), volume_m3=args.volume_m3,
                                         supply_temperature_k=args.temperature_k)
            tests.append((name, test))
        origin = f'Chamber tests measured on a rig: {", ".join(args.from_csv)}; V = {args.volume_m3:g} m^3.'
    else:
        plant = scenario.load(args.scenario).plant if args.scenario else PlantParams()
        low, high = args.low_pa, args.high_pa
        if not 0.0 < low < high < plant.supply_pressure_pa:
            msg = (f'need 0 < --low-pa < --high-pa < the supply pressure ({plant.supply_pressure_pa:.0f} Pa abs); '
                   f'got {low:g} and {high:g}.')
            raise UserError(msg)
        voltages_in = _voltages(args.charging_voltages, 5.0, 10.0)
        voltages_out = _voltages(args.discharging_voltages, 0.0, 5.0)
        for i, u in enumerate(voltages_in):
            tests.append((f'{u:.2f} V', run_test(plant, u, low, high, seed=args.seed + i)))
        for i, u in enumerate(voltages_out):
            tests.append((f'{u:.2f} V', run_test(plant, u, high, low, seed=args.seed + 100 + i)))
        origin = (f'Chamber B between {low:.0f} and {high:.0f} Pa abs; valve B at '
                  f'{", ".join(f"{u:g}" for u in voltages_in + voltages_out)} V; seed {args.seed}.')
        if args.save_tests:
            folder = Path(args.save_tests)
            folder.mkdir(parents=True, exist_ok=True)
            for label, test in tests:
                thermal.write_test_csv(folder / f'chamber_test_{label.replace(" ", "")}.csv', test)
            print(f'tests written to {folder} (the --from-csv format)')
    charging = [(label, t) for label, t in tests if t.delivered_mass_kg[-1] > 0.0]
    discharging = [(label, t) for label, t in tests if t.delivered_mass_kg[-1] <= 0.0]
    if not charging or not discharging:
        msg = 'need at least one charging and one discharging test (delivered mass rising and falling).'
        raise UserError(msg)
    try:
        model, fits = thermal.identify([t for _, t in charging], [t for _, t in discharging])
    except ValueError as exc:
        raise UserError(str(exc)) from None
    print('| path | test | from -> to [kPa] | duration [s] | a |')
    print('|---|---|---|---|---|')
    for (label, _), f, path in zip(charging + discharging, fits,
                                   ['charging'] * len(charging) + ['discharging'] * len(discharging), strict=True):
        print(f'| {path} | {label} | {f.start_pa / 1e3:.0f} -> {f.end_pa / 1e3:.0f} | '
              f'{f.duration_s:.3f} | {f.alpha:.3f} |')
    command = 'pneumatic-arc identify-thermal ' + ' '.join(shlex.quote(a) for a in sys.argv[2:])
    thermal.save(out, model, 'Polytropic factors a_in, a_out of Eq. (1), fitted to chamber tests at fixed volume.\n'
                             f'Produced by: {command.strip()}\n{origin}\n'
                             'The seed uses a_in = 1.4, a_out = 1.0; a (volume change) keeps the seed\'s 1.2.')
    if args.plot:
        from pneumatic_arc.evaluation.figures import thermal_figure

        thermal_figure([t for _, t in charging + discharging], fits, [label for label, _ in charging + discharging],
                       Path(args.plot))
        print(f'fits plotted to {args.plot}')
    print(f'wrote {out}: alpha_in = {model.alpha_in:.4f}, alpha_out = {model.alpha_out:.4f}')
    return 0


def _voltages(text: str, lo: float, hi: float) -> list[float]:
    """A list of valve voltages strictly inside (lo, hi) from "u1 u2 ..."."""
    try:
        values = [float(v) for v in text.replace(',', ' ').split()]
    except ValueError:
        values = []
    if not values or not all(lo < v < hi for v in values):
        msg = f'voltages {text!r}: give numbers between {lo:g} and {hi:g} V, e.g. "{(lo + hi) / 2:g}".'
        raise UserError(msg)
    return values
