"""The ``gerotor`` command. Model runs, sweeps, bag tools and reports need no ROS graph."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from gerotor_ros.core.errors import GerotorError
from gerotor_ros.core.params import ParamSet, load_params_file

NODE_MODULES = {'band_rms': 'gerotor_ros.nodes.band_rms'}
"""Executable name to module; every module defines ``SPECS`` (its ParamSet)."""


def node_specs(node: str) -> ParamSet:
    """Return the ParamSet of ``node`` without importing ROS where the node does not need it."""
    if node not in NODE_MODULES:
        raise GerotorError(f'unknown node {node!r}; known: {", ".join(NODE_MODULES)}')
    specs: ParamSet = importlib.import_module(NODE_MODULES[node]).SPECS
    return specs


def _cmd_params(args: argparse.Namespace) -> int:
    specs = node_specs(args.node)
    if args.check:
        values = specs.validate(load_params_file(args.check, args.node))
        print(f'{args.check}: {len(values)} parameters of {args.node} valid')
        return 0
    print(specs.markdown_table())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``gerotor``."""
    parser = argparse.ArgumentParser(prog='gerotor', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    params = sub.add_parser('params', help='show or check the parameters of a node')
    params.add_argument('node', choices=sorted(NODE_MODULES))
    params.add_argument('--check', metavar='YAML', help='validate a --params-file for the node')
    params.set_defaults(func=_cmd_params)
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
