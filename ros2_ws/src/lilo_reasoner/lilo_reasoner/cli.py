"""`lilo reasoner decide|crossval|standin`: one decision for a logged scene; the model against the evidence rule
on cross-validated learning records; build the stand-in memory.

Heavy modules (torch, llama.cpp, the simulator) are imported inside the handlers so that ``lilo --help``
stays fast.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _config(args: argparse.Namespace):
    from lilo_reasoner.config import ReasonerConfig

    cfg = ReasonerConfig.from_yaml(args.config) if args.config else ReasonerConfig()
    options = (
        ('backend', args.backend),
        ('model', args.model),
        ('order', args.order),
        ('vote', args.vote),
        ('llm_role', args.llm_role),
    )
    changes = {k: v for k, v in options if v}
    if args.deadline is not None:
        changes['deadline_s'] = args.deadline
    if args.openai_url:
        changes['openai_url'] = args.openai_url
    return ReasonerConfig.from_dict({**cfg.to_dict(), **changes}, source='lilo reasoner options')


def _decide(args: argparse.Namespace) -> int:
    from lilo_reasoner.reasoner import Reasoner
    from lilo_reasoner.scenes import SceneSource
    from lilo_reasoner.standin_memory import load_memory, retrieval_for

    cfg = _config(args)
    memory = load_memory(args.memory)
    source = SceneSource(args.data, args.split, checkpoint=memory.checkpoint)
    (ref,) = source.refs(tokens=[args.scenario])
    (scene,) = source.scenes(ref, (args.iteration,))
    retrieval = retrieval_for(memory, scene.embedding, k=cfg.examples, exclude_token=scene.token)
    reasoner = Reasoner(cfg)
    try:
        reasoner.warm()  # the static prefix, as the node does at start: the latency is one decision's
        decision = reasoner.decide(scene.description, retrieval)
        _, prompt = reasoner.prompt(scene.description, retrieval)
    finally:
        reasoner.close()
    out = {
        'scenario': scene.token,
        'scenario_type': scene.scenario_type,
        'iteration': scene.iteration,
        'prompt_tokens': prompt.tokens,
        'prompt_chars': len(prompt.text),
        'examples': prompt.examples,
        'truncated': list(prompt.truncated),
        'neighbours': [
            {'scenario_token': n.scenario_token, 'scenario_type': n.scenario_type, 'distance': round(n.distance, 4)}
            for n in retrieval.neighbours
        ],
        'cluster_id': retrieval.cluster_id,
        **decision.to_dict(),
    }
    if args.show_prompt:
        out['prompt'] = prompt.text
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        if args.show_prompt:
            print(prompt.text + '\n' + '-' * 80)
        fb = f' (fallback: {decision.fallback}: {decision.fallback_detail})' if decision.fallback else ''
        print(f'{scene.token} [{scene.scenario_type}] prompt {prompt.tokens} tokens, {prompt.examples} examples')
        print(f'decision {decision.candidate_id} = {decision.behavior.identity} by {decision.backend}{fb}')
        print(f'rationale: {decision.rationale}')
        print(f'latency {decision.latency_ms:.0f} ms (answer complete after {decision.total_ms:.0f} ms)')
    return 0


def _crossval(args: argparse.Namespace) -> int:
    from lilo_memory.bank import MemoryBank
    from lilo_reasoner.crossval import reasoner_crossval

    with MemoryBank.open(args.memory, readonly=True) as bank:
        out = reasoner_crossval(bank, _config(args), args.grid, args.limit)
    if not args.json:
        out = {k: v for k, v in out.items() if k != 'records'}
    print(json.dumps(out, indent=1, sort_keys=True))
    return 0


def _standin(args: argparse.Namespace) -> int:
    from lilo_reasoner.scenes import SceneSource
    from lilo_reasoner.standin_memory import build_standin

    source = SceneSource(args.data, args.split)
    out = Path(args.out)
    memory = build_standin(
        source, tuple(args.presets), args.per_type, Path(args.eval_dir or out.with_suffix('.eval')), args.workers
    )
    memory.save(out)
    print(
        f'{out}: {len(memory.experiences)} experiences of split {args.split}, presets {", ".join(memory.presets)}, '
        f'{len(memory.proven)} clusters with a proven behavior'
    )
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    from lilo_reasoner.config import LLM_ROLES, VOTES

    p.add_argument('--config', help='reasoner config YAML (ReasonerConfig keys); options below override it')
    p.add_argument('--backend', choices=('llama_cpp', 'openai', 'memory_vote'))
    p.add_argument('--model', help='packaged model name (smollm2, gemma3-270m) or a GGUF path')
    p.add_argument('--order', choices=('choice_first', 'reasoning_first'))
    p.add_argument('--deadline', type=float, help='seconds before the memory_vote fallback')
    p.add_argument('--openai-url', help='OpenAI-compatible server for --backend openai')
    p.add_argument('--vote', choices=VOTES, help="decision rule: evidence, cluster_first (the paper's) or neighbours")
    p.add_argument('--llm-role', choices=LLM_ROLES, help='vote evidence: the model decides always or only where close')


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'reasoner',
        help='the LLM reasoner: decide a behavior for a scene, build the stand-in memory',
        description='The 15 s reasoner: prompt, constrained LLM decision, memory-vote fallback.',
    )
    sub = p.add_subparsers(dest='reasoner_command', metavar='ACTION', required=True)

    d = sub.add_parser('decide', help='one decision for one logged scene')
    d.add_argument('--memory', required=True, help='memory file (today: a stand-in from `lilo reasoner standin`)')
    d.add_argument('--data', required=True, help='dataset folder (DIR/maps, DIR/splits/<split>/*.db)')
    d.add_argument(
        '--split',
        default='learn14-hard',
        help='split holding the scenario (default: learn14-hard, one the memory learns from; val14 and '
        'test14-hard are for scoring, and nothing in the prompt may be tuned on what they show)',
    )
    d.add_argument('--scenario', required=True, metavar='TOKEN', help='scenario token')
    d.add_argument('--iteration', type=int, default=0, help='the frame to decide at (default: 0, the start)')
    d.add_argument('--show-prompt', action='store_true', help='print the prompt too')
    d.add_argument('--json', action='store_true', help='print one JSON object')
    _common(d)
    d.set_defaults(func=_decide)

    c = sub.add_parser(
        'crossval', help='leave-one-out on learning records: where the model departs from the evidence rule'
    )
    c.add_argument('--memory', required=True, help='a LiloDriver memory (.db) of learning records with outcomes')
    c.add_argument('--grid', default='default', help='grid whose library (grid + presets) the regret is over')
    c.add_argument('--limit', type=int, help='at most this many records')
    c.add_argument('--json', action='store_true', help='print every record too')
    _common(c)
    c.set_defaults(func=_crossval)

    s = sub.add_parser('standin', help='build the stand-in memory from real closed-loop evaluations')
    s.add_argument('--data', required=True, help='dataset folder')
    s.add_argument('--split', default='train', help='learning split (train or learn14-hard; default train)')
    s.add_argument('--per-type', type=int, default=2, help='scenarios per type (default 2)')
    s.add_argument(
        '--presets', nargs='+', default=['default', 'cautious', 'assertive', 'wide_offsets', 'crawl'], metavar='NAME'
    )
    s.add_argument('--eval-dir', help='where the evaluations are cached (default: OUT with suffix .eval)')
    s.add_argument('--workers', type=int, default=None, help='simulation processes (default: CPU count)')
    s.add_argument('--out', required=True, help='memory JSON file to write')
    s.set_defaults(func=_standin)
