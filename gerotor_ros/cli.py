"""The ``gerotor`` command. Model runs, sweeps, bag tools and reports need no ROS graph.

Why this module is long (~600 lines): it is the whole command-line surface, the argparse
tree and one thin ``_cmd_*`` function per command that hands over to the packages below;
no logic of its own lives here, and ``gerotor -h`` reads from one place.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

from gerotor_ros.core.errors import GerotorError
from gerotor_ros.core.params import load_params_file
from gerotor_ros.executables import NODE_NAMES
from gerotor_ros.specs import monitoring_params, node_params, node_specs


def _cmd_params(args: argparse.Namespace) -> int:
    specs = node_specs(args.node)
    if args.check:
        # What the node does with the file: every section must apply to a node, unknown
        # names are errors, and the checks across parameters run too.
        values = node_params(args.node, [args.check])
        print(f'{args.check}: {len(values)} parameters of {args.node} valid')
        return 0
    print(specs.markdown_table())
    return 0


def _model_params(args: argparse.Namespace) -> Any:
    from gerotor_ros.core.model.params import ModelParams

    values: dict[str, Any] = {}
    if args.params:
        values.update(load_params_file(args.params, 'model'))
    for item in args.set or []:
        name, _, text = item.partition('=')
        if not _:
            raise GerotorError(f'--set expects NAME=VALUE, got {item!r}')
        value = yaml.safe_load(text)
        if isinstance(value, str):  # YAML 1.1 reads 1e12 (no dot) as a string
            try:
                value = float(value)
            except ValueError:
                pass
        values[name] = value
    if args.fluctuation_factor is not None:
        values['fluctuation_factor'] = args.fluctuation_factor
    if args.half_backlash_mm is not None:
        values['half_backlash_12_m'] = values['half_backlash_23_m'] = args.half_backlash_mm * 1e-3
    return ModelParams.from_mapping(values)


def _protocol(args: argparse.Namespace) -> Any:
    from gerotor_ros.core.model.analysis import Protocol

    return Protocol(
        mesh_periods=args.mesh_periods,
        discard_periods=args.discard_periods,
        sample_rate_hz=args.sample_rate_hz,
        substeps=args.substeps,
        band_high_hz=0.45 * args.sample_rate_hz,
        sidebands=args.sidebands,
    )


def _cmd_model_run(args: argparse.Namespace) -> int:
    from gerotor_ros.study.sweeps import run_point

    path = run_point(_model_params(args), args.speed_rpm, _protocol(args), Path(args.out))
    print(f'wrote {path} (+ run.csv, spectra.csv, run.png)')
    return 0


def _cmd_model_sweep(args: argparse.Namespace) -> int:
    from gerotor_ros.study.sweeps import write_sweep

    path = write_sweep(
        args.kind,
        _model_params(args),
        _protocol(args),
        Path(args.out),
        jobs=args.jobs,
        quick=args.quick,
    )
    print(f'wrote {path} (+ sweep.csv, sweep.png)')
    return 0


def _cmd_model_critical(args: argparse.Namespace) -> int:
    from gerotor_ros.core.model.critical import critical_fluctuation_factors

    params = _model_params(args)
    rows = []
    for speed in args.speed_rpm:
        found = critical_fluctuation_factors(params, speed, _protocol(args))
        rows.append(found.as_dict())
        print(
            f'{speed:7.0f} rpm: contact loss from lambda {found.contact_loss}, back-side '
            f'contact from lambda {found.back_side} ({found.runs} runs)',
            file=sys.stderr,
        )
    document = {'critical_fluctuation_factor': rows, 'parameters': params.as_dict()}
    text = json.dumps(document, indent=2) + '\n'
    if args.out:
        Path(args.out).write_text(text)
    else:
        print(text, end='')
    return 0


def _cmd_model_checklist(args: argparse.Namespace) -> int:
    from gerotor_ros.study.checklist import plot_checklist, run_checklist

    out = Path(args.out)
    if not _writable_dir(out):
        return 2
    document = run_checklist(
        out, jobs=args.jobs, progress=lambda text: print(text, file=sys.stderr)
    )
    for check in document['checks']:
        print(check['line'])
    print(f'score {document["score"]}/{document["items"]}')
    plot_checklist(document, out)
    print(f'wrote {out / "checklist.json"} (+ checklist.png)')
    return 0


def _cmd_up(args: argparse.Namespace) -> int:
    from gerotor_ros.ros.bringup import run_up

    record = Path(args.record) if args.record else None
    status = run_up(
        args.scenario,
        Path(args.out),
        args.duration,
        args.rate_factor,
        record=record,
        composed=args.composed,
        restart=not args.no_restart,
        foxglove=args.foxglove,
    )
    raised = [a for a in status.alerts if a.level in ('WARN', 'ERROR')]
    logs = Path(args.out) / 'logs'
    print(f'{len(raised)} alert level change(s) to WARN/ERROR; node logs in {logs}')
    if record is not None:
        print(f'bag: {record}')
    # 0 clean, 3 nodes crashed and were restarted, 1 a node failed (docs/nodes.md, gerotor up).
    return status.exit_code


def _cmd_bag_info(args: argparse.Namespace) -> int:
    from gerotor_ros.bag.info import bag_info, format_info

    summary = bag_info(Path(args.bag))
    print(json.dumps(summary, indent=2) if args.json else format_info(summary))
    return 1 if summary['problems'] and not summary['topics'] else 0


def _cmd_bag_import(args: argparse.Namespace) -> int:
    from gerotor_ros.bag.importer import import_recording

    summary = import_recording(
        [Path(f) for f in args.files],
        Path(args.out),
        args.channel_map,
        sample_rate_hz=args.sample_rate_hz,
        block_size=args.block_size,
        speed_rpm=args.speed_rpm,
        speed_channel=args.speed_channel,
        teeth=args.teeth,
        rotor_lobes=args.rotor_lobes,
        storage=args.storage,
    )
    speed = f', {summary.encoder_readings} encoder readings' if summary.encoder_readings else ''
    for note in summary.notes:
        print(f'gerotor: warning: {note}', file=sys.stderr)
    print(
        f'bag: {summary.bag} ({summary.seconds:.2f} s at {summary.sample_rate_hz:g} Hz, '
        f'{summary.blocks} blocks of {", ".join(summary.channels)}{speed})'
    )
    return 0


def _cmd_replay(args: argparse.Namespace) -> int:
    from gerotor_ros.bag.report import replay_and_report

    start = time.monotonic()

    def progress(done_s: float, total_s: float) -> None:
        rate = done_s / max(time.monotonic() - start, 1e-9)
        print(
            f'\rreplay: {done_s:7.1f} s of data ({rate:5.1f}x real time)',
            end='',
            file=sys.stderr,
            flush=True,
        )

    if args.jobs < 1:
        print(f'error: --jobs must be at least 1, got {args.jobs}', file=sys.stderr)
        return 2
    params = _monitoring_params(args)
    out = Path(args.out)
    if not _writable_dir(out):
        return 2
    model_params = None
    if args.model_params:
        from gerotor_ros.core.model.params import ModelParams

        values = load_params_file(args.model_params, 'model')
        if not values:  # a sim_rig file: its model.* parameters
            rig = load_params_file(args.model_params, 'sim_rig')
            values = {k[6:]: v for k, v in rig.items() if k.startswith('model.')}
        model_params = ModelParams.from_mapping(values)
    document, _, page = replay_and_report(
        Path(args.bag),
        out,
        params,
        args.model_seconds,
        args.jobs,
        progress,
        note=lambda text: print(f'\n{text}', file=sys.stderr),
        diagnose=args.diagnose,
        model_params=model_params,
    )
    print(file=sys.stderr)
    for problem in document['problems']:
        print(f'warning: {problem}', file=sys.stderr)
    diagnosis = document.get('diagnosis')
    if diagnosis and 'error' not in diagnosis:
        ff, margin = diagnosis['fluctuation_factor'], diagnosis['margin']
        critical = diagnosis['critical_fluctuation_factor']['contact_loss']
        print(
            f'diagnosis at {diagnosis["speed_rpm"]:.0f} rpm: lambda {ff["estimate"]:.2f} '
            f'[{ff["low"]:.2f}, {ff["high"]:.2f}], critical {critical}, margin '
            f'{margin["estimate"]}, impacts predicted: {diagnosis["impact_regime_predicted"]}'
        )
    written = sorted(f.name for f in page.parent.iterdir() if f.suffix in ('.json', '.png'))
    print(f'report: {page} (+ {", ".join(written)})')
    return 0


def _cmd_fleet(args: argparse.Namespace) -> int:
    from gerotor_ros.fleet.bags import find_bags
    from gerotor_ros.fleet.run import run_fleet
    from gerotor_ros.fleet.settings import FleetSettings

    if args.window_s <= 0 or args.workers < 0 or args.model_seconds < 0:
        print(
            'gerotor: error: --window-s must be > 0, --workers and --model-seconds >= 0',
            file=sys.stderr,
        )
        return 2
    if args.id_from:
        import re

        try:
            re.compile(args.id_from)
        except re.error as exc:
            print(f'gerotor: error: --id-from {args.id_from!r}: {exc}', file=sys.stderr)
            return 2
    bags = find_bags(args.bags, recursive=args.recursive)
    out = Path(args.out)
    if not _writable_dir(out):
        return 2
    settings = FleetSettings(
        out=str(out.resolve()),
        params=_monitoring_params(args),
        model_seconds=args.model_seconds,
        window_s=args.window_s,
        id_from=args.id_from,
    )
    print(f'fleet: {len(bags)} bags', file=sys.stderr)
    run = run_fleet(
        bags,
        settings,
        scheduler=args.scheduler,
        scheduler_file=args.scheduler_file,
        workers=args.workers,
        force=args.force,
        progress=lambda text: print(text, file=sys.stderr, flush=True),
    )
    print(
        f'fleet: {run.count("done")} replayed, {run.count("current")} current, '
        f'{run.count("failed")} failed; {run.rows} rows in {run.table} (+ fleet.csv); '
        f'page {run.page}'
    )
    # 0: every bag has a report; 1: some failed (listed in fleet.json and fleet.html).
    return 1 if run.count('failed') else 0


def _monitoring_params(args: argparse.Namespace) -> Any:
    """Return the monitors' parameters of replay-like commands (files, then options)."""
    params = monitoring_params(args.params_file or [])
    if args.baseline:
        params = params.with_detector(baseline_file=str(Path(args.baseline).resolve()))
    if args.speed_rpm is not None:
        params = params.with_tsa(speed_rpm=args.speed_rpm)
    if args.angle_source is not None:
        params = params.with_tsa(angle_source=args.angle_source)
    return params


def _writable_dir(out: Path) -> bool:
    """Create ``out`` and check it takes files, before a long run (error printed if not)."""
    if out.exists() and not out.is_dir():
        print(f'gerotor: error: --out {out} exists and is not a directory', file=sys.stderr)
        return False
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / '.gerotor-write-test'
        probe.write_bytes(b'')
        probe.unlink()
    except OSError as exc:
        print(f'gerotor: error: --out {out}: {exc.strerror or exc}', file=sys.stderr)
        return False
    return True


def _cmd_baseline(args: argparse.Namespace) -> int:
    from gerotor_ros.bag.replay import replay_bag
    from gerotor_ros.core.monitoring.baseline import MIN_FRAMES, BaselineLearner

    params = monitoring_params(args.params_file or [])
    channel = params.detector['channel']
    learner = BaselineLearner(channel, args.bin_rpm)  # ParameterError: exit 2
    out = Path(args.out)
    if out.is_dir():
        print(f'gerotor: error: --out {out} is a directory', file=sys.stderr)
        return 2
    for bag in args.bags:
        result, contents = replay_bag(Path(bag), keep_frames=True, params=params)
        frames = [v for c, _, v in result.frames if c == channel]
        for values in frames:
            learner.add(values.get('speed_rpm', float('nan')), values)
        raised = sorted({a['name'] for a in result.alerts})
        note = f'; alerts {", ".join(raised)}: is it healthy?' if raised else ''
        print(f'{bag}: {len(frames)} frames of {channel}{note}', file=sys.stderr)
        learner.sources.append(str(bag))
    if not learner.stats:
        print(
            f'gerotor: error: no frame of {channel} with a speed in {args.bags}', file=sys.stderr
        )
        return 2
    document = learner.document()
    indicators = document['indicators']
    if not indicators:
        print(
            f'gerotor: error: no speed bin of {args.bin_rpm:g} rpm holds {MIN_FRAMES} frames of '
            f'{channel} (about {MIN_FRAMES * params.tsa["frame_s"]:.1f} s of healthy data at '
            'one speed): record longer, or widen --bin-rpm',
            file=sys.stderr,
        )
        return 2
    learner.write(out)
    speeds = sorted({round(r['rpm_low'] / args.bin_rpm) for rows in indicators.values()
                     for r in rows})  # fmt: skip
    left_out = sorted(set(learner.stats) - set(indicators))
    note = f'; left out for too little data: {", ".join(left_out)}' if left_out else ''
    print(
        f'baseline: {out} ({len(indicators)} indicators, '
        f'{speeds[0] * args.bin_rpm:g}-{(speeds[-1] + 1) * args.bin_rpm:g} rpm in '
        f'{len(speeds)} bins of {args.bin_rpm:g} rpm{note})'
    )
    return 0


def _model_options(parser: argparse.ArgumentParser, out_required: bool = True) -> None:
    if out_required:
        parser.add_argument('--out', required=True, help='output directory')
    else:
        parser.add_argument('--out', help='write the JSON here instead of standard output')
    parser.add_argument('--params', metavar='YAML', help='model parameters (section "model")')
    parser.add_argument(
        '--set', action='append', metavar='NAME=VALUE', help='override one model parameter'
    )
    parser.add_argument(
        '--fluctuation-factor', type=float, help='dynamic fluctuation factor lambda'
    )
    parser.add_argument('--half-backlash-mm', type=float, help='half backlash of both meshes (mm)')
    parser.add_argument(
        '--mesh-periods', type=int, default=500, help='simulated mesh periods (500)'
    )
    parser.add_argument(
        '--discard-periods', type=int, default=300, help='discarded transient (300)'
    )
    parser.add_argument('--sample-rate-hz', type=float, default=51200.0, help='output rate (Hz)')
    parser.add_argument('--substeps', type=int, default=4, help='RK4 steps per output sample')
    parser.add_argument('--sidebands', type=int, default=0, help='pump sidebands included in rms0')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``gerotor``."""
    parser = argparse.ArgumentParser(prog='gerotor', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    params = sub.add_parser('params', help='show or check the parameters of a node')
    params.add_argument('node', choices=NODE_NAMES)
    params.add_argument('--check', metavar='YAML', help='validate a --params-file for the node')
    params.set_defaults(func=_cmd_params)

    model = sub.add_parser('model', help='dynamic model of the idle gear set (no ROS)')
    model_sub = model.add_subparsers(dest='model_command', required=True)
    run = model_sub.add_parser('run', help='one operating point: run.json, CSV, figures')
    run.add_argument('--speed-rpm', type=float, default=700.0, help='input speed (rpm)')
    _model_options(run)
    run.set_defaults(func=_cmd_model_run)
    sweep = model_sub.add_parser('sweep', help='speed, fluctuation or backlash sweep')
    sweep.add_argument(
        '--kind', required=True, choices=['speed', 'fluctuation', 'backlash', 'speed_fluctuation']
    )
    sweep.add_argument('--jobs', type=int, default=2, help='worker processes (2)')
    sweep.add_argument('--quick', action='store_true', help='thinned grid for a smoke run')
    _model_options(sweep)
    sweep.set_defaults(func=_cmd_model_sweep)
    critical = model_sub.add_parser(
        'critical',
        help='critical fluctuation factors: first contact loss and first back-side contact',
    )
    critical.add_argument(
        '--speed-rpm', type=float, nargs='+', default=[700.0], help='input speed(s) (rpm)'
    )
    _model_options(critical, out_required=False)
    critical.set_defaults(func=_cmd_model_critical)
    checklist = model_sub.add_parser(
        'checklist', help="the study's 21-item checklist on model and rig runs: PASS/FAIL per item"
    )
    checklist.add_argument('--out', required=True, help='directory for checklist.json/.png')
    checklist.add_argument('--jobs', type=int, default=2, help='worker processes (2)')
    checklist.set_defaults(func=_cmd_model_checklist)

    up = sub.add_parser('up', help='start the simulated rig and its monitors, with a live status')
    up.add_argument(
        'scenario', nargs='?', default='healthy_700', help='config/scenarios/<name>.yaml'
    )
    up.add_argument(
        '--duration', type=float, help='simulated seconds, then stop (default: until Ctrl-C)'
    )
    up.add_argument(
        '--rate-factor', type=float, default=1.0, help='simulation speed relative to real time'
    )
    up.add_argument('--out', default='out/up', help='directory for the node logs')
    up.add_argument('--record', metavar='BAG', help='also record the run into this bag directory')
    up.add_argument(
        '--composed',
        action='store_true',
        help='run band_rms, tsa and detector in one process (less CPU, less isolation)',
    )
    up.add_argument(
        '--foxglove',
        action='store_true',
        help='also serve a live view for Foxglove on ws://127.0.0.1:8765 (foxglove node)',
    )
    up.add_argument(
        '--no-restart',
        action='store_true',
        help='stop the whole graph when a node exits unexpectedly (default: restart it)',
    )
    up.set_defaults(func=_cmd_up)

    bag = sub.add_parser('bag', help='bag tools')
    bag_sub = bag.add_subparsers(dest='bag_command', required=True)
    info = bag_sub.add_parser('info', help='topics, counts, duration, stream description, gaps')
    info.add_argument('bag')
    info.add_argument('--json', action='store_true', help='machine-readable output')
    info.set_defaults(func=_cmd_bag_info)
    imp = bag_sub.add_parser(
        'import', help='a WAV/FLAC, TDMS, CSV or MAT recording into a contract bag'
    )
    imp.add_argument(
        'files', nargs='+', metavar='FILE',
        help='the recording(s) (.wav, .flac, .tdms, .csv, .mat); several are joined in order',
    )  # fmt: skip
    imp.add_argument('--out', required=True, help='bag directory to create')
    imp.add_argument(
        '--channel-map',
        nargs='+',
        required=True,
        metavar='MAP',
        help='name:unit:source[:scale[:sensitivity_mv]] per channel, as for the daq node '
        '(source: column index, CSV column, TDMS group/channel, MAT variable[/column])',
    )
    imp.add_argument('--sample-rate-hz', type=float, default=0.0, help='if the file has none')
    imp.add_argument('--block-size', type=int, default=1024, help='samples per block (1024)')
    imp.add_argument('--speed-rpm', type=float, default=0.0, help='constant input speed (rpm)')
    imp.add_argument(
        '--speed-channel', default='', help='channel of the map holding the input speed (rpm)'
    )
    imp.add_argument('--teeth', type=int, nargs=3, metavar='Z', help='input idle output teeth')
    imp.add_argument('--rotor-lobes', type=int, help='lobes of the gerotor inner rotor')
    imp.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    imp.set_defaults(func=_cmd_bag_import)

    replay = sub.add_parser('replay', help='replay a bag offline against the model: report')
    replay.add_argument('bag')
    replay.add_argument('--out', required=True, help='report directory')
    replay.add_argument(
        '--jobs',
        type=int,
        default=min(2, os.cpu_count() or 1),
        help='processes analysing the channels (default: 2, or 1 on a single core)',
    )
    replay.add_argument(
        '--model-seconds', type=float, default=4.0, help='simulated seconds (0 = no model)'
    )
    replay.add_argument(
        '--diagnose',
        action='store_true',
        help='fit the drag-torque fluctuation factor to the model and give the margin to '
        'rattle (report.json "diagnosis"); needs an encoder or a tach',
    )
    replay.add_argument(
        '--model-params',
        metavar='YAML',
        help="the rig's model for --diagnose: a parameter file with a /**/model: section "
        '(as gerotor model reads) or a sim_rig file with model.* parameters; default: the '
        "model in the bag's daq/info, else the defaults",
    )

    fleet = sub.add_parser(
        'fleet', help='replay many bags on Dask (local or a cluster): one table, trends'
    )
    fleet.add_argument(
        'bags', nargs='+', metavar='BAG', help='bag directories, directories of bags or globs'
    )
    fleet.add_argument('--out', required=True, help='fleet directory (table, page, bags/)')
    fleet.add_argument(
        '--recursive', action='store_true', help='search directories (and ** globs) for bags'
    )
    cluster = fleet.add_mutually_exclusive_group()
    cluster.add_argument(
        '--scheduler',
        default='',
        metavar='ADDRESS',
        help='existing Dask scheduler, tcp://HOST:8786',
    )
    cluster.add_argument(
        '--scheduler-file', default='', metavar='FILE', help="an existing scheduler's file"
    )
    fleet.add_argument(
        '--workers', type=int, default=0,
        help='processes of the local cluster (default: one per core)',
    )  # fmt: skip
    fleet.add_argument(
        '--window-s', type=float, default=10.0, help='analysis window of the table (s, 10)'
    )
    fleet.add_argument(
        '--id-from', default='', metavar='REGEX',
        help='pump id from the bag path: named groups pump and rig, or the first group',
    )  # fmt: skip
    fleet.add_argument(
        '--force', action='store_true', help='replay every bag, even those whose report is current'
    )
    fleet.add_argument(
        '--model-seconds', type=float, default=4.0, help='simulated seconds per bag (0 = no model)'
    )
    for options in (replay, fleet):
        options.add_argument(
            '--params-file',
            action='append',
            metavar='YAML',
            help='ROS 2 parameter file of the monitors (/**/tsa:, /**/band_rms:, /**/detector:); '
            'repeatable, later files win, as for the nodes',
        )
        options.add_argument(
            '--baseline',
            metavar='FILE',
            help='healthy levels from gerotor baseline (relative thresholds)',
        )
        options.add_argument(
            '--speed-rpm',
            type=float,
            help='constant input speed of a recording without tach or encoder (rpm)',
        )
        options.add_argument(
            '--angle-source',
            choices=['auto', 'tach', 'encoder', 'constant', 'tacholess'],
            help='where the shaft angle comes from (default: the tsa parameter, auto)',
        )
    fleet.set_defaults(func=_cmd_fleet)

    baseline = sub.add_parser(
        'baseline', help='learn healthy levels per speed band from healthy bags'
    )
    baseline.add_argument('bags', nargs='+', metavar='BAG')
    baseline.add_argument('--out', required=True, help='baseline YAML file to write')
    baseline.add_argument(
        '--bin-rpm', type=float, default=100.0, help='width of the speed bins (rpm, 100)'
    )
    baseline.add_argument(
        '--params-file', action='append', metavar='YAML', help="the monitors' parameter files"
    )
    baseline.set_defaults(func=_cmd_baseline)
    replay.set_defaults(func=_cmd_replay)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``gerotor`` command; errors are one line on stderr and exit code 2."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except GerotorError as exc:
        print(f'gerotor: error: {exc}', file=sys.stderr)
        return 2
    return code


if __name__ == '__main__':
    raise SystemExit(main())
