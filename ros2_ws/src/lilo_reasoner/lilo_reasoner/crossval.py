"""Where the model departs from the evidence rule, and whether that helps (`lilo reasoner crossval`).

On the learning records of a memory (lilo_memory.crossval refuses any other split) whose outcome vectors
are complete, each record is looked up in the memory without it (``MemoryBank.search(..., exclude=token)``:
its neighbours, cluster and evidence as if it had never been met), and decided from its stored motion
description twice: by the evidence rule (``memory_vote`` with ``vote: evidence``) and by the model on the same
prompt (``llm_role: always``, lockstep: no deadline). The record's own outcome vector then scores both:
regret = its best library score - the chosen behavior's score. The ``ambiguous`` row is the model deciding only
where the rule's choice and the best other estimate are within ``ambiguity_margin``, the rule elsewhere, and
``regret_by_margin`` the same at each of :data:`MARGINS` (where the default margin is chosen).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lilo_reasoner.backends.memory_vote import evidence_is_clear, memory_vote
from lilo_reasoner.candidates import build_candidates
from lilo_reasoner.config import LOCKSTEP, ReasonerConfig


def reasoner_crossval(bank, cfg: ReasonerConfig, grid: str | None = None, limit: int | None = None) -> dict:
    """The module doc's comparison over the library of ``grid``; ``limit``: the first records only."""
    from lilo_memory.crossval import learning_outcomes
    from lilo_memory.library import behavior_library
    from lilo_reasoner.reasoner import Reasoner

    out, width = learning_outcomes(bank, behavior_library(grid))
    rows = np.flatnonzero(out.complete(width))[:limit]
    cfg = dataclasses.replace(cfg, vote='evidence', llm_role='always', **LOCKSTEP)
    reasoner = Reasoner(cfg)
    records = []
    try:
        reasoner.warm()
        for row in rows:
            token = bank.tokens[row]
            r = bank.search(bank.embeddings()[row], bank.config.k, exclude=token)
            rule, _ = memory_vote(r, build_candidates(r, reasoner.presets, None, cfg.evidence_candidates), 'evidence')
            d = reasoner.decide(bank.descriptions[row], r)
            clear = evidence_is_clear(r, cfg.ambiguity_margin)
            gap = abs(r.evidence[0].gain - r.evidence[1].gain) if len(r.evidence) > 1 else None
            scores = out.scores[row, :width]
            rule_col, model_col = out.column(rule.behavior), out.column(d.behavior)
            records.append(
                {
                    'token': token,
                    'scenario_type': bank.types[row],
                    'oracle': float(scores.max()),
                    'rule': rule.behavior.identity,
                    'model': d.behavior.identity,
                    'rule_score': float(scores[rule_col]) if rule_col is not None and rule_col < width else None,
                    'model_score': float(scores[model_col]) if model_col is not None and model_col < width else None,
                    'clear': clear,
                    'gap': gap,
                    'fallback': d.fallback,
                    'choice_ms': float(d.latency_ms),
                    'prompt_tokens': int(d.prompt_tokens),
                }
            )
    finally:
        reasoner.close()
    return {'model': reasoner.model, 'records': records, **summary(records)}


def summary(records: list[dict]) -> dict:
    scored = [r for r in records if r['rule_score'] is not None and r['model_score'] is not None]
    if not scored:
        return {'decisions': 0}
    oracle = np.array([r['oracle'] for r in scored])
    rule = np.array([r['rule_score'] for r in scored])
    model = np.array([r['model_score'] for r in scored])
    clear = np.array([r['clear'] for r in scored])
    ambiguous = np.where(clear, rule, model)
    departs = np.array([r['rule'] != r['model'] for r in scored])
    ms = np.array([r['choice_ms'] for r in records])
    return {
        'decisions': len(scored),
        'regret_rule': float((oracle - rule).mean()),
        'regret_model': float((oracle - model).mean()),
        'regret_ambiguous_only': float((oracle - ambiguous).mean()),
        'departures': int(departs.sum()),
        'departures_better': int((departs & (model > rule)).sum()),
        'departures_worse': int((departs & (model < rule)).sum()),
        'ambiguous_decisions': int((~clear).sum()),
        'departures_where_ambiguous': int((departs & ~clear).sum()),
        'fallbacks': sum(1 for r in records if r['fallback']),
        'regret_by_margin': by_margin(scored, oracle, rule, model),
        'choice_ms_median': float(np.median(ms)),
        'choice_ms_p95': float(np.percentile(ms, 95)),
    }


#: The ``ambiguity_margin`` values whose regret the crossval reports (choose the margin on learning records).
MARGINS = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0)


def by_margin(scored: list[dict], oracle: np.ndarray, rule: np.ndarray, model: np.ndarray) -> dict[str, dict]:
    """Per ``ambiguity_margin``: how many decisions the model would take (the rule's choice and the best other
    estimate within the margin) and the mean regret of the model there and the rule elsewhere."""
    gap = np.array([np.inf if r['gap'] is None else r['gap'] for r in scored])
    out = {}
    for m in MARGINS:
        asked = gap <= m
        out[f'{m:g}'] = {'asked': int(asked.sum()), 'regret': float((oracle - np.where(asked, model, rule)).mean())}
    return out
