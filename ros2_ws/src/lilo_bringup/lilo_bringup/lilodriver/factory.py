"""``lilodriver`` in lilo_sim_bridge's planner registry (the ``lilo.planners`` entry point).

``lilo eval --planner lilodriver --memory M [--reasoner B] [--model PATH] [--lockstep]`` calls :func:`build` once per
scenario in each worker; the memory, the reasoner and the encoder are opened once per process (cached by
their arguments), because loading torch weights or a GGUF model per scenario would cost more than the drive.
"""

from __future__ import annotations

from functools import lru_cache

from lilo_bringup.lilodriver.planner import LiloDriverPlanner, NoMemory
from lilo_common.errors import ConfigError
from lilo_common.scenario import Scenario

DEFAULT_REASONER = 'llama_cpp'
#: ``--memory none``: the "without memory" ablation (empty retrievals; the encoder is the default one).
NO_MEMORY = 'none'


@lru_cache(maxsize=4)
def open_memory(path: str):
    """The memory bank at ``path``, opened read-only (the planner only retrieves)."""
    from lilo_memory.bank import MemoryBank

    return MemoryBank.open(path, readonly=True)


@lru_cache(maxsize=4)
def open_embedder(memory_path: str | None):
    """The memory's own encoder (lilo_memory refuses a checkpoint that changed), the statistics vector for a
    statistics-keyed memory (the "without scene encoder" ablation); the default encoder without a memory."""
    if memory_path is None:
        from lilo_encoder.inference import SceneEmbedder

        return SceneEmbedder(None, threads=1)
    from lilo_bringup.lilodriver.statistics import StatisticsEmbedder, is_statistics_memory
    from lilo_memory.operations import embedder_for

    bank = open_memory(memory_path)
    return StatisticsEmbedder() if is_statistics_memory(bank) else embedder_for(bank, threads=1)


@lru_cache(maxsize=8)
def open_reasoner(backend: str, model: str | None, lockstep: bool = False, llm_role: str | None = None):
    """The reasoner of ``backend`` (and ``model``); ``lockstep``: the drive waits for the model
    (:data:`lilo_reasoner.config.LOCKSTEP`) instead of falling back after the wall-clock deadline; ``llm_role``:
    the config's (None: its default, the model deciding only where the evidence is close)."""
    from lilo_reasoner.config import LOCKSTEP, ReasonerConfig
    from lilo_reasoner.reasoner import Reasoner

    cfg = (
        {'backend': backend}
        | ({'model': model} if model else {})
        | (LOCKSTEP if lockstep else {})
        | ({'llm_role': llm_role} if llm_role else {})
    )
    reasoner = Reasoner(ReasonerConfig.from_dict(cfg))
    # the static prompt prefix once per process, as the reasoner node does at start: otherwise each evaluation
    # worker's first decision pays it (about 2.4 s) and misses its deadline
    reasoner.warm()
    return reasoner


def planner_identity(options: dict) -> dict:
    """``options`` with ``memory_digest``, the content digest of the memory, and ``decision_code``, the version of
    the code that decides with it (lilo_sim_bridge's ``planner_identity`` hook): results made with a memory or a
    decision rule that changed since are never reused. Run before
    any scenario, it also refuses (LiloError naming the file) a memory that is missing or corrupt or whose
    encoder checkpoint is missing or changed, which would fail every scenario of a run that exits 0."""
    from lilo_bringup.lilodriver.statistics import is_statistics_memory
    from lilo_memory.bank import MemoryBank
    from lilo_memory.code_version import decision_version
    from lilo_memory.operations import check_encoder

    options = {**options, 'decision_code': decision_version()}
    memory = options.get('memory')
    if not memory or memory == NO_MEMORY:
        return options
    # opened afresh, not through the cache: an SQLite connection must not be inherited by forked workers
    with MemoryBank.open(str(memory), readonly=True) as bank:
        if not is_statistics_memory(bank):
            check_encoder(bank)  # the file only, not loaded: the workers are forked after this
        return {**options, 'memory_digest': bank.digest()}


def check_decision_code(code: str | None) -> None:
    """ConfigError unless ``code`` (:func:`planner_identity`'s ``decision_code``, None: not recorded) is the
    decision code this process runs: a worker on other code (a Ray node not updated) would record its
    decisions under the identity of the code the evaluation started with."""
    from lilo_memory.code_version import decision_version

    if code is not None and code != decision_version():
        raise ConfigError(
            f'this worker runs LiloDriver decision code {decision_version()}, the evaluation started with {code}: '
            'update the worker, or rerun the evaluation'
        )


def current_memory(path: str, digest: str | None = None):
    """The memory at ``path`` with its view brought up to date (the cached read-only bank would otherwise
    drive on what it read first); with ``digest``, a ConfigError unless that is still its content."""
    bank = open_memory(path)
    bank.refresh()
    if digest is not None and bank.digest() != digest:
        raise ConfigError(
            f'memory {path} changed since this evaluation started (content {bank.digest()}, the evaluation '
            f'{digest}); run the evaluation again'
        )
    return bank


def build(
    scenario: Scenario,
    memory: str | None = None,
    reasoner: str = DEFAULT_REASONER,
    model: str | None = None,
    options=None,
    lockstep: bool = False,
    memory_digest: str | None = None,
    llm_role: str | None = None,
    decision_code: str | None = None,
) -> LiloDriverPlanner:
    """A LiloDriver planner on memory ``memory`` with the ``reasoner`` backend (and its ``model``); ``lockstep``:
    see :func:`open_reasoner`; ``memory_digest`` and ``decision_code`` (:func:`planner_identity`): the memory
    content and the decision code the evaluation started with, refused if they differ now; ``llm_role``: see
    :func:`open_reasoner`."""
    check_decision_code(decision_code)
    if not memory:
        raise ConfigError(
            f'planner lilodriver needs a memory: lilo eval --planner lilodriver --memory M (or {NO_MEMORY!r})'
        )
    if memory == NO_MEMORY:
        bank, embedder = NoMemory(), open_embedder(None)
    else:
        bank, embedder = current_memory(str(memory), memory_digest), open_embedder(str(memory))
    decider = open_reasoner(reasoner or DEFAULT_REASONER, model, bool(lockstep), llm_role)
    return LiloDriverPlanner(bank, decider, embedder, options=options)
