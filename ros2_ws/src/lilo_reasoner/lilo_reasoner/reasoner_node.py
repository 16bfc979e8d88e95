"""reasoner node: the behavior decision at scenario start and every ``period_s`` of sim time.

A thin adapter around :class:`lilo_reasoner.reasoner.Reasoner`. It keeps the motion descriptions and memory
retrievals of the current scenario by frame (the route starts a scenario); a decision is due at the scenario's
first frame and then at the first frame ``period_s`` after the last decision's, as in the direct run, and is
made on the earliest due frame whose description and retrieval are both in (their stamps, not the node's
clock, say which frame they describe: under rclpy a timer made ready by /clock may run before the tick's
retrieval arrives, and a decision on the previous frame's scene would differ from the direct run's). Why by
frame and not the newest of each: under DDS the two streams run apart. Perception describes frame 1 as soon
as sim_bridge sends it, while the encoder and the memory may still be on frame 0; keeping only the newest
description would move the start decision to frame 1, and a planner waiting in lockstep for frame 0's
decision would wait for good. It decides off
the callback thread (``blocking: false``), so callbacks keep flowing and the planner keeps the last behavior
meanwhile. The behavior command goes out from the first timer tick after the
behavior is known (with ``choice_first``, as soon as the candidate id is: the rationale is still being
written), the decision record once the answer is complete. A decision past its deadline has already been
replaced by the memory vote inside the reasoner. Both are stamped with the frame decided on (the interfaces'
rule: a stamp is the frame a message describes), not the node's clock, which under DDS may already read a
later tick: the planner applies a decision from that frame on, and in lockstep waits for it there
(:class:`lilo_common.runtime.decisions.DecisionSchedule`, which both keep).

Publishes the behavior command (source ``reasoner``, or ``memory`` for a memory-vote decision, with the
rationale) for the planner, and the full record on the reasoner-decision topic.

Readiness: the model is loaded and its static prompt prefix evaluated (``Reasoner.warm``) before the node
reports up on ``/lilo/graph/ready`` (with the warm-up time), so no retrieval arrives while it warms; each
scenario is acknowledged when its route arrives.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import Future, ThreadPoolExecutor

from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.runtime import topics
from lilo_common.runtime.decisions import DecisionSchedule
from lilo_common.runtime.host import STREAM, LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import Readiness
from lilo_memory.retrieval import Retrieval
from lilo_memory.retrieval_msg import msg_to_retrieval
from lilo_reasoner.config import BACKENDS, MAX_WAIT_S, ORDERS, ReasonerConfig
from lilo_reasoner.decision import Decision
from lilo_reasoner.reasoner import Reasoner

TICK_S = 0.1
#: frames each input stream keeps while its partner lags: as many as a stream's subscription queue holds
PENDING_FRAMES = STREAM.depth


class ReasonerNode(LiloNode):
    NAME = 'reasoner_node'
    PACKAGE = 'lilo_reasoner'
    PARAMETERS = (
        ParamSpec('backend', str, 'llama_cpp, openai or memory_vote', choices=BACKENDS),
        ParamSpec('model', str, 'packaged model name (smollm2, gemma3-270m) or a GGUF path'),
        ParamSpec('n_threads', int, 'llama.cpp threads', minimum=1, maximum=64),
        ParamSpec('order', str, 'choice_first or reasoning_first', choices=ORDERS),
        ParamSpec('deadline_s', float, 'later answers fall back to the memory vote', minimum=0.01, maximum=MAX_WAIT_S),
        ParamSpec(
            'rationale_s', float, 'seconds the rationale may take after the choice', minimum=0.0, maximum=MAX_WAIT_S
        ),
        ParamSpec(
            'nice', int, 'niceness of the inference thread (0 in lockstep: the drive waits)', minimum=0, maximum=19
        ),
        ParamSpec('period_s', float, 'sim seconds between decisions', minimum=0.5, maximum=600.0),
        ParamSpec('openai_url', str, 'OpenAI-compatible server for backend openai'),
        ParamSpec('blocking', bool, 'decide inside the callback (lockstep reproducibility) instead of a thread'),
    )

    def __init__(self, host):
        super().__init__(host)
        p = self.params
        self.cfg = ReasonerConfig(
            backend=p.backend,
            model=p.model,
            n_threads=p.n_threads,
            order=p.order,
            deadline_s=p.deadline_s,
            rationale_s=p.rationale_s,
            nice=p.nice,
            openai_url=p.openai_url,
        )
        self.reasoner = Reasoner(self.cfg)
        if self.reasoner.missing:
            self.log.error('%s; deciding by memory vote', self.reasoner.missing)
        began = time.perf_counter()  # the compute it took (the lockstep host's steady clock stands still meanwhile)
        self.reasoner.warm()
        warmup_s = time.perf_counter() - began
        self.pool = None if p.blocking else ThreadPoolExecutor(max_workers=1, thread_name_prefix='reasoner_node')
        self.pending: tuple[str, int, Future] | None = None  # (scenario, frame stamp, decision)
        self.early: Decision | None = None  # the pending decision's behavior, known before its rationale
        self.commanded = False  # the pending decision's command is out
        self.token = ''
        # by frame stamp, the frames a decision may still be due on (module doc: one stream may run ahead)
        self.descriptions: dict[int, str] = {}
        self.retrievals: dict[int, Retrieval] = {}
        self.schedule = DecisionSchedule(p.period_s)
        pub = host.create_publisher
        self.command_pub = pub(
            topics.BEHAVIOR_COMMAND.name, topics.BEHAVIOR_COMMAND.msgtype, topics.BEHAVIOR_COMMAND.qos
        )
        self.record_pub = pub(
            topics.REASONER_DECISION.name, topics.REASONER_DECISION.msgtype, topics.REASONER_DECISION.qos
        )
        self.subscribe(topics.ROUTE, self.on_route)
        self.subscribe(topics.MOTION_DESCRIPTION, self.on_description)
        self.subscribe(topics.MEMORY_RETRIEVAL, self.on_retrieval)
        self.timer(TICK_S, self.on_timer)
        self.log.info(
            'reasoner: backend %s, model %s, %s, deadline %.2f s, every %.1f s',
            p.backend,
            self.reasoner.model or '-',
            p.order,
            p.deadline_s,
            p.period_s,
        )
        self.readiness = Readiness(host)
        self.readiness.up(warmup_s, f'model {self.reasoner.model} warm' if self.reasoner.model else '')

    # --- inputs -----------------------------------------------------------------------------------

    def on_route(self, msg) -> None:
        token = codecs.msg_to_route(msg).scenario_token
        if token != self.token:
            self.token = token
            self.descriptions.clear()
            self.retrievals.clear()
            self.schedule.reset()
        self.readiness.scenario(token)

    def on_description(self, msg) -> None:
        if msg.scenario_token == self.token:
            self.descriptions[codecs.stamp_us(msg)] = msg.text
            self.step()

    def on_retrieval(self, msg) -> None:
        if msg.scenario_token == self.token:
            self.retrievals[codecs.stamp_us(msg)] = msg_to_retrieval(msg)
            self.step()

    def on_timer(self) -> None:
        self.step()

    # --- deciding ---------------------------------------------------------------------------------

    def step(self) -> None:
        if self.pending is not None:
            token, frame_us, future = self.pending
            if token == self.token and not self.commanded and self.early is not None:
                self.publish_command(self.early, frame_us)
                self.commanded = True
            if not future.done():
                return
            self.pending = None
            if token == self.token:
                self.publish(future.result(), frame_us, command=not self.commanded)
        frame_us = self.due_frame()
        if frame_us is None:
            return  # no frame with both its description and its retrieval that a decision is due on
        description, retrieval = self.descriptions.pop(frame_us), self.retrievals.pop(frame_us)
        self.schedule.decided(frame_us)
        self.due_frame()  # drops the frames before the next due one
        if self.pool is None:
            self.publish(self.reasoner.decide(description, retrieval), frame_us)
        else:
            self.early, self.commanded = None, False
            future = self.pool.submit(self.reasoner.decide, description, retrieval, None, self.on_choice)
            self.pending = (self.token, frame_us, future)

    def due_frame(self) -> int | None:
        """The earliest frame a decision is due on whose description and retrieval are both in. Frames no
        decision is due on are dropped, and each side keeps at most its newest ``PENDING_FRAMES`` (a stream
        whose partner stopped, e.g. a dead memory, must not grow without bound)."""
        for frames in (self.descriptions, self.retrievals):
            for stamp in sorted(frames)[: max(len(frames) - PENDING_FRAMES, 0)]:
                del frames[stamp]
            for stamp in [s for s in frames if not self.schedule.due(s)]:
                del frames[stamp]
        both = self.descriptions.keys() & self.retrievals.keys()
        return min(both) if both else None

    def on_choice(self, d: Decision) -> None:
        """From the inference thread: the behavior is known; the next timer tick sends it."""
        self.early = d

    def command_msg(self, d: Decision, frame_us: int):
        source = 'memory' if d.backend == 'memory_vote' else 'reasoner'
        command = codecs.BehaviorCommandData(
            d.behavior.name, d.behavior.value_hash, d.behavior.to_dict(), source, d.rationale, frame_us
        )
        return codecs.behavior_command_to_msg(command)

    def publish_command(self, d: Decision, frame_us: int) -> None:
        self.command_pub.publish(self.command_msg(d, frame_us))
        self.log.info('behavior %s by %s after %.0f ms', d.behavior.identity, d.backend, d.latency_ms)

    def publish(self, d: Decision, frame_us: int, command: bool = True) -> None:
        """The decision record (its command carries the rationale), and the command unless it is out already."""
        msg = self.command_msg(d, frame_us)
        if command:
            self.command_pub.publish(msg)
        self.record_pub.publish(
            make(
                topics.REASONER_DECISION.msgtype,
                header=msg.header,
                scenario_token=self.token,
                command=msg,
                candidate_id=d.candidate_id,
                backend=d.backend,
                model=d.model,
                latency_ms=float(d.latency_ms),
                total_ms=float(d.total_ms),
                prompt_tokens=int(d.prompt_tokens),
                completion_tokens=int(d.completion_tokens),
                prompt_hash=d.prompt_hash,
                fallback=d.fallback,
                fallback_detail=d.fallback_detail,
            )
        )
        fb = f' [fallback {d.fallback}: {d.fallback_detail}]' if d.fallback else ''
        self.log.info(
            'decision %s by %s in %.0f ms%s: %s',
            d.behavior.identity,
            d.backend,
            d.latency_ms,
            fb,
            json.dumps(d.rationale),
        )

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)
        self.reasoner.close()


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(ReasonerNode, args)


if __name__ == '__main__':  # python -m lilo_reasoner.reasoner_node --ros-args --params-file FILE
    raise SystemExit(main())
