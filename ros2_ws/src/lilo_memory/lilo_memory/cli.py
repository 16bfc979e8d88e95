"""`lilo memory init|add|evolve|outcomes|crossval|search|info|measure|library|report`: the memory bank from the command line.

Heavy modules are imported inside the handlers so that ``lilo --help`` stays fast.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _print(data, as_json: bool) -> None:
    if as_json:
        print(json.dumps(data, indent=1, sort_keys=True, default=str))
    else:
        for key, value in data.items():
            print(f'{key}: {value}')


def _init(args) -> int:
    from lilo_memory.config import MemoryConfig
    from lilo_memory.operations import init_memory

    cfg = MemoryConfig.from_yaml(args.config) if args.config else MemoryConfig()
    with init_memory(args.out, Path(args.encoder), cfg) as bank:
        _print({'memory': str(bank.path), 'encoder_hash': bank.encoder_hash, 'dim': bank.dim}, args.json)
    return 0


def _warn(text: str | None) -> None:
    if text:
        print(f'lilo memory: warning: {text}', file=sys.stderr)


def _add(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.operations import add_from_dataset, undriven_warning

    with MemoryBank.open(args.memory) as bank:
        out = add_from_dataset(
            bank,
            args.data,
            args.split,
            args.types,
            args.per_type,
            not args.no_simulate,
            args.workers or 1,
            tuple(args.cache_from),
        )
        for skip in out['skipped']:
            _warn(f'skipped {skip["log"]} (scenario {skip["token"]}): {skip["reason"]}')
        if not args.no_simulate:
            _warn(undriven_warning(bank))
    _print(out, args.json)
    return 0


def _evolve(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.evolve import evolve

    with MemoryBank.open(args.memory) as bank:
        out = evolve(
            bank,
            args.data,
            grid=args.grid,
            halving=args.halving,
            workers=args.workers,
            use_ray=args.ray,
            ray_address=args.ray_address,
            cache_from=tuple(args.cache_from),
        )
    _print(out, args.json)
    return 0


def _outcomes(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.outcomes import fill_outcomes

    top = None if args.top == 'all' else int(args.top)
    with MemoryBank.open(args.memory) as bank:
        out = fill_outcomes(bank, args.data, args.grid, top, args.workers or 1, tuple(args.cache_from))
    _print(out, args.json)
    return 0


def _crossval(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.crossval import crossval, format_table
    from lilo_memory.library import behavior_library

    with MemoryBank.open(args.memory, readonly=True) as bank:
        out = crossval(bank, args.data, tuple(args.features), library=behavior_library(args.grid))
    if args.json:
        print(json.dumps(out, indent=1, sort_keys=True))
    else:
        print(format_table(out))
    return 0


def _search(args) -> int:
    from dataclasses import asdict

    from lilo_memory.bank import MemoryBank, check_k
    from lilo_memory.operations import search_scenario, undriven_warning

    if args.k is not None:
        check_k(args.k)  # before the encoder loads
    with MemoryBank.open(args.memory, readonly=True) as bank:
        _warn(undriven_warning(bank))
        r = search_scenario(bank, args.data, args.scenario, args.split, args.k)
    data = asdict(r)
    for n, nb in zip(data['neighbours'], r.neighbours, strict=True):
        n['best_behavior'] = nb.best_behavior.identity
    data['proven_behavior'] = r.proven_behavior.identity if r.proven_behavior else None
    if args.json:
        print(json.dumps(data, indent=1, sort_keys=True))
    else:
        print(f'cluster {r.cluster_id}, proven behavior {data["proven_behavior"]} (+{r.proven_gain:.2f})')
        for n in r.neighbours:
            print(
                f'  {n.distance:.4f} {n.scenario_token} [{n.scenario_type}] cluster {n.cluster_id} '
                f'best {n.best_behavior.identity} {n.best_score:.1f} (default {n.default_score:.1f})'
            )
    return 0


def _info(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.operations import undriven_warning

    with MemoryBank.open(args.memory, readonly=True) as bank:
        info = bank.info()
        _warn(undriven_warning(bank))
    if args.json:
        print(json.dumps(info, indent=1, sort_keys=True))
    else:
        keys = ('path', 'records', 'encoder_hash', 'index', 'eps', 'min_samples', 'noise', 'results_cached')
        keys += ('without_default_drive',)
        for key in (*keys, 'scored_by_older_code'):
            print(f'{key}: {info[key]}')
        a = info['anchor']
        settled = f'{a["identity"]} (chosen over {a["rows"]} of {a["checked"]} records)' if a else 'not settled yet'
        print(f'anchor: {settled}')
        for c in info['clusters']:
            print(f'  cluster {c["id"]}: {c["size"]} records, proven {c["proven_identity"]} (+{c["proven_gain"]:.2f})')
    return 0


def _report(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.report import write_report

    with MemoryBank.open(args.memory, readonly=True) as bank:
        paths = write_report(bank, Path(args.out))
    for p in paths:
        print(p)
    return 0


def _measure(args) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_memory.measure import measure

    with MemoryBank.open(args.memory, readonly=args.scratch is None) as bank:
        out = measure(
            bank, args.data, args.query_split, args.types, args.per_type, args.scratch, args.grid, args.workers or 2
        )
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0


def _library(args) -> int:
    from lilo_common.atomic import write_text_atomic
    from lilo_memory.library_runs import library_table
    from lilo_memory.rivals import markdown_lines

    fixed_from = tuple(s for s in (args.fixed_from or '').split(',') if s)
    table = library_table(
        args.data,
        args.split,
        Path(args.out),
        args.grid,
        fixed_from,
        args.types,
        args.per_type,
        args.workers or 1,
        tuple(args.cache_from),
        drives=args.drive_cache,
    )
    data = {'split': args.split, **table.to_dict()}
    write_text_atomic(Path(args.out) / f'table-{args.split}.json', json.dumps(data, indent=1, sort_keys=True))
    print('\n'.join(markdown_lines(table, args.split)))
    if args.json:
        print(json.dumps(data, sort_keys=True))
    return 0


def cache_from(q) -> None:
    q.add_argument(
        '--cache-from',
        nargs='*',
        default=[],
        metavar='MEMORY',
        help='other memory files whose simulation caches are read first (same scenario and code version)',
    )


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'memory',
        help='the memory bank: init, add, evolve, outcomes, crossval, search, info, report',
        description='Memory bank of experienced scenarios, their clusters and proven behaviors.',
    )
    sub = p.add_subparsers(dest='memory_command', metavar='ACTION', required=True)

    def common(q, memory=True, data=False):
        if memory:
            q.add_argument('--memory', required=True, help='memory file (SQLite)')
        if data:
            q.add_argument('--data', required=True, help='dataset folder (DIR/maps, DIR/splits/<split>/*.db)')
        q.add_argument('--json', action='store_true', help='print JSON')

    q = sub.add_parser('init', help='create an empty memory for an encoder checkpoint')
    q.add_argument('--encoder', required=True, help='encoder checkpoint (.pt) whose embeddings the memory holds')
    q.add_argument('--out', required=True, help='memory file to create (never overwritten)')
    q.add_argument('--config', help='memory config YAML (MemoryConfig fields); default: the built-in defaults')
    common(q, memory=False)
    q.set_defaults(func=_init)

    q = sub.add_parser('add', help="add a split's scenarios (embedded, driven with the default behavior)")
    common(q, data=True)
    q.add_argument('--split', required=True, help='split name (or a folder of .db logs)')
    q.add_argument('--types', nargs='*', metavar='TYPE', help='only these scenario types')
    q.add_argument('--per-type', type=int, help='at most this many scenarios per type')
    q.add_argument('--no-simulate', action='store_true', help='store the experiences without a default drive')
    q.add_argument('--workers', type=int, help='local simulation processes (default 1)')
    cache_from(q)
    q.set_defaults(func=_add)

    q = sub.add_parser('evolve', help='cluster, then prove a behavior per changed cluster (grid search)')
    common(q, data=True)
    q.add_argument('--grid', default='default', help='packaged grid name (default, small) or a grid YAML file')
    q.add_argument('--halving', action='store_true', help='successive halving instead of the full grid')
    q.add_argument('--workers', type=int, help='local simulation processes (default: CPU count)')
    q.add_argument('--ray', action='store_true', help='simulate on Ray instead of the local pool')
    q.add_argument('--ray-address', help='Ray cluster address (default: a local 2-CPU cluster)')
    cache_from(q)
    q.set_defaults(func=_evolve)

    q = sub.add_parser('outcomes', help="fill the records' outcome vectors: their scores under the library")
    common(q, data=True)
    q.add_argument('--grid', default='default', help='grid whose library (grid + presets) is simulated')
    q.add_argument(
        '--top',
        default='all',
        help="'all': every library behavior on every record; N: the default and the N behaviors the record's "
        "neighbours' evidence rates highest",
    )
    q.add_argument('--workers', type=int, help='local simulation processes (default 1)')
    cache_from(q)
    q.set_defaults(func=_outcomes)

    q = sub.add_parser('crossval', help='leave-one-scenario-out regret of the evidence rule on learning records')
    common(q)
    q.add_argument('--data', help='dataset folder: needed for the statistics features')
    q.add_argument(
        '--features',
        nargs='+',
        default=['embedding'],
        choices=('embedding', 'statistics', 'both'),
        help='retrieval features compared (default: embedding)',
    )
    q.add_argument('--grid', default='default', help='grid whose library (grid + presets) the regret is over')
    q.set_defaults(func=_crossval)

    q = sub.add_parser('search', help='the k nearest records and the cluster of one dataset scenario')
    common(q, data=True)
    q.add_argument('--scenario', required=True, help='scenario token')
    q.add_argument('--split', help='split holding the scenario (default: the record of that token)')
    q.add_argument('--k', type=int, help="neighbours (default: the memory's k)")
    q.set_defaults(func=_search)

    q = sub.add_parser('info', help='records, clusters, proven behaviors and validation scores')
    common(q)
    q.set_defaults(func=_info)

    q = sub.add_parser('measure', help='cluster purity, kNN accuracy and headroom recovered on a query split')
    common(q, data=True)
    q.add_argument('--query-split', required=True, help='split whose scenarios are looked up (never stored)')
    q.add_argument('--types', nargs='*', metavar='TYPE', help='focus types (default: all)')
    q.add_argument('--per-type', type=int, help='at most this many query scenarios per type')
    q.add_argument('--scratch', help='scratch memory caching the query simulations; given: measure headroom')
    q.add_argument('--grid', default='default', help='grid whose best candidate is the oracle')
    q.add_argument('--workers', type=int, help='simulation processes (default 2)')
    q.set_defaults(func=_measure)

    q = sub.add_parser(
        'library', help='every library behavior on every scenario of a split: default, best fixed, per type, oracle'
    )
    common(q, memory=False, data=True)
    q.add_argument('--split', required=True, help='the split scored')
    q.add_argument('--out', required=True, help='folder kept for resuming: OUT/<split>/<token>.json per scenario')
    q.add_argument('--grid', default='default', help='the grid whose candidates open the library (then the presets)')
    q.add_argument(
        '--fixed-from',
        metavar='SPLIT[,SPLIT]',
        help='choose best fixed and the best per type on these splits (e.g. train,learn14-hard); default: hindsight',
    )
    q.add_argument('--types', nargs='*', metavar='TYPE', help='only these scenario types')
    q.add_argument('--per-type', type=int, help='at most this many scenarios per type (every split)')
    q.add_argument('--workers', type=int, help='local simulation processes (default 1)')
    q.add_argument(
        '--drive-cache',
        metavar='DIR',
        help="share the scored split's drives with `lilo eval --drive-cache DIR`: take theirs, keep every one simulated",
    )
    cache_from(q)
    q.set_defaults(func=_library)

    q = sub.add_parser('report', help='a picture of the embedding space with clusters, and a table')
    common(q)
    q.add_argument('--out', required=True, help='folder for clusters.png and clusters.md')
    q.set_defaults(func=_report)
