"""The `lilo` command line: one entry point for the offline tooling.

Sub-commands are contributed by the packages through the ``lilo.commands`` entry-point group, so that
lilo_common (at the bottom of the import graph) does not import the packages above it. Each entry point
names a ``register(subparsers)`` function that adds one sub-parser and sets ``func`` on it; ``func(args)``
returns the process exit code.

Expected failures (bad input files, unknown tokens) raise :class:`LiloError`; the CLI prints its message
and exits with status 2, without a traceback. So does an ``OSError`` (an output folder below a regular file,
a full disk, a permission): it names the path and the system's reason, which is all the user can act on.
Ctrl-C and SIGTERM stop a command with ``interrupted`` and status 130 (:mod:`lilo_common.stopping`); the
program (``main()`` without ``argv``) then ends at once, without waiting for helper threads.
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import entry_points

from lilo_common.errors import LiloError
from lilo_common.stopping import end_interrupted, terminate_as_interrupt

#: The exit status of a command stopped by Ctrl-C or SIGTERM (128 + SIGINT, as a shell reports it).
INTERRUPTED = 130


def describe_os_error(err: OSError) -> str:
    """One line: the path(s) and the system's reason, e.g. ``cannot write out/x: Not a directory``."""
    paths = ' -> '.join(str(p) for p in (err.filename, err.filename2) if p is not None)
    reason = err.strerror or str(err) or type(err).__name__
    return f'{paths}: {reason}' if paths else reason


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='lilo', description='LiloDriver offline tooling: data, evaluation, training, benchmarks.'
    )
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for ep in sorted(entry_points(group='lilo.commands'), key=lambda e: e.name):
        ep.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status. Without ``argv`` this is the program (``lilo``, ``python -m
    lilo_common.cli``), which an interrupt ends; with it, a call in process (tests, the experiments' memory
    steps), which gets :data:`INTERRUPTED` back."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 0 if args.command is None else 2
    try:
        with terminate_as_interrupt():  # `kill` stops a long command as Ctrl-C does (lilo_common.stopping)
            return int(args.func(args) or 0)
    except LiloError as err:
        print(f'lilo {args.command}: error: {err}', file=sys.stderr)
        return 2
    except OSError as err:
        print(f'lilo {args.command}: error: {describe_os_error(err)}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'lilo {args.command}: interrupted', file=sys.stderr)
        if argv is None:
            end_interrupted(INTERRUPTED)
        return INTERRUPTED


if __name__ == '__main__':
    sys.exit(main())
