"""The robot's zenoh link: telemetry publisher, command server, and the client calls robotctl uses.

Threading. The zenoh Python API is synchronous, and the daemon's asyncio loop must never wait on
it, so:

* ``TelemetryPublisher.publish(topic, msg)`` only appends to a bounded queue and returns at once
  (False, and counted, when the queue is full). One worker thread validates, serialises and
  ``put``s in order, then hands the message to the sinks (e.g. the MCAP ``Recorder``).
* ``CommandServer`` receives queries through a zenoh ring channel and handles them in its own
  thread: validate (``commands.validate_command``), ask the daemon (the handler), reply.

The command handoff. The daemon supplies ``handler(command) -> Decision | Future[Decision]``; the
server waits up to ``timeout`` seconds for the Future and replies with the daemon's decision.
``loop_handler(loop, decide)`` builds the handler for an asyncio daemon: ``decide`` runs on the
loop thread (``call_soon_threadsafe``) and must not block. When the loop does not get to it within
the timeout, the Future is cancelled and ``decide`` never runs, so a command the client was told
is rejected is never applied later. (A hand-written handler keeps that guarantee by calling
``future.set_running_or_notify_cancel()`` before acting.)
"""

from __future__ import annotations

import asyncio
import json
import logging
import queue
import re
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import CancelledError, Future
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

import zenoh
from pydantic import BaseModel, ValidationError

from .commands import SAFETY_COMMANDS, Decision, GoalPolicy, OperatorCommand, make_reply, validate_command
from .messages import (
    TELEMETRY,
    CommandReply,
    command_key,
    now_ns,
    telemetry_key,
    valid_robot_id,
)
from .zenoh_config import ZenohConfig, ZenohConfigError, session_config

log = logging.getLogger(__name__)

Sink = Callable[[str, dict[str, Any], int], None]
Handler = Callable[[OperatorCommand], "Decision | Future[Decision]"]

_JSON = zenoh.Encoding.APPLICATION_JSON


class ZenohLinkError(RuntimeError):
    """The zenoh session could not be opened (bad endpoint, refused login, no router)."""


def _zenoh_reason(exc: Exception) -> str:
    """zenoh's error text without the Rust source location it appends."""
    return str(exc).split(" at /", 1)[0].strip()


def open_session(cfg: ZenohConfig) -> zenoh.Session:
    """Open the robot's session from its ``[zenoh]`` configuration."""
    conf = session_config(cfg)
    try:
        return zenoh.open(conf)
    except Exception as exc:  # zenoh.ZError and friends
        where = cfg.listen if cfg.mode == "peer" else cfg.routers
        raise ZenohLinkError(f"cannot open the zenoh {cfg.mode} session on {where}: {_zenoh_reason(exc)}") from exc


def open_client(conf: zenoh.Config, connect: Iterable[str]) -> zenoh.Session:
    """Open a client session; ZenohLinkError with a readable reason when nobody answers."""
    try:
        return zenoh.open(conf)
    except Exception as exc:
        raise ZenohLinkError(
            f"no zenoh peer or router accepted the connection on {', '.join(connect)}"
            f" (is robotd running and listening there? are user and password right?) [{_zenoh_reason(exc)}]"
        ) from exc


class _Flush:
    """Queue marker: the worker sets ``done`` when it reaches it."""

    def __init__(self) -> None:
        self.done = threading.Event()


_PLAIN_CHUNK = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


class _Counters:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._c: Counter[str] = Counter()

    def add(self, key: str, n: int = 1) -> int:
        with self._lock:
            self._c[key] += n
            return self._c[key]

    def snapshot(self) -> dict[str, int]:
        with self._lock:
            return dict(self._c)


# --------------------------------------------------------------------------- telemetry
#: Topics whose puts wait for the link instead of being dropped: zenoh's default (DROP) loses a put
#: that finds its batch queue exhausted for a moment, as in a burst (robotd sends one when it
#: resumes after a stall). Waiting happens in the telemetry worker, never in the control loop; the
#: high-rate topics keep DROP, the freshest state being what matters.
TOPIC_CONGESTION: dict[str, zenoh.CongestionControl] = {"events": zenoh.CongestionControl.BLOCK}


class TelemetryPublisher:
    """Publishes telemetry under ``robot/<robot_id>/<topic>`` from a worker thread.

    topic: a key of ``messages.TELEMETRY``; message: that topic's model, or a mapping that
    validates as it. Invalid messages are dropped and counted (``stats()["invalid"]``), never
    raised. With ``serve_latest`` the newest message of each topic also answers zenoh queries on
    its key (``robotctl status`` uses this). ``sinks`` get ``(topic, message_dict, log_time_ns)``
    after each put, in the worker thread.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        *,
        queue_size: int = 256,
        sinks: Iterable[Sink] = (),
        serve_latest: bool = True,
    ) -> None:
        if not valid_robot_id(robot_id):
            raise ValueError(f"robot_id {robot_id!r} is not a plain key chunk")
        self.robot_id = robot_id
        self._session = session
        self._sinks = list(sinks)
        self._counters = _Counters()
        self._queue: queue.Queue[tuple[str, Any, int] | _Flush | None] = queue.Queue(maxsize=queue_size)
        self._latest: dict[str, bytes] = {}
        self._latest_lock = threading.Lock()
        self._publishers = {
            topic: session.declare_publisher(
                telemetry_key(robot_id, topic), encoding=_JSON, congestion_control=TOPIC_CONGESTION.get(topic)
            )
            for topic in TELEMETRY
        }
        self._queryables = []
        if serve_latest:
            for topic in TELEMETRY:
                self._queryables.append(
                    session.declare_queryable(telemetry_key(robot_id, topic), self._latest_answer(topic))
                )
        self._closed = False
        self._worker = threading.Thread(target=self._run, name=f"telemetry-{robot_id}", daemon=True)
        self._worker.start()

    # -- caller side (any thread, never blocks)
    def publish(self, topic: str, message: BaseModel | Mapping[str, Any]) -> bool:
        """Queue one message; False (counted as dropped_queue_full / dropped_closed) if not queued."""
        if self._closed:
            self._counters.add("dropped_closed")
            return False
        try:
            self._queue.put_nowait((topic, message, now_ns()))
        except queue.Full:
            if self._counters.add("dropped_queue_full") == 1:
                log.warning("telemetry queue full: dropping messages (counted in health.telemetry)")
            return False
        return True

    def stats(self) -> dict[str, int]:
        """Counters: published, invalid, dropped_queue_full, dropped_closed, put_errors, sink_errors."""
        return self._counters.snapshot()

    def flush(self, timeout: float = 2.0) -> bool:
        """Wait until everything queued so far has been handled; False on timeout.

        Blocks the caller: for shutdown and tests, not for the control loop.
        """
        marker = _Flush()
        try:
            self._queue.put(marker, timeout=timeout)
        except queue.Full:
            return False
        return marker.done.wait(timeout)

    def close(self, timeout: float = 2.0) -> None:
        """Publish what is queued (up to ``timeout``), then undeclare everything. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._queue.put(None, timeout=timeout)
        except queue.Full:
            log.warning("telemetry queue still full at close; dropping the rest")
        self._worker.join(timeout)
        for q in self._queryables:
            q.undeclare()
        self._queryables.clear()
        if self._worker.is_alive():
            # Stuck in a sink: leave the publishers to the session's close rather than undeclare
            # them under the worker's feet.
            log.warning("telemetry worker did not finish within %.1f s; abandoning it", timeout)
            return
        for p in self._publishers.values():
            p.undeclare()

    def __enter__(self) -> TelemetryPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- worker side
    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if isinstance(item, _Flush):
                item.done.set()
                continue
            self._send(*item)

    def _invalid(self, topic: str, reason: str) -> None:
        n = self._counters.add("invalid")
        if n <= 10 or n % 1000 == 0:
            log.warning("telemetry %r dropped (%d so far): %s", topic, n, reason)

    def _send(self, topic: str, message: Any, log_time_ns: int) -> None:
        model = TELEMETRY.get(topic)
        if model is None:
            self._invalid(topic, f"unknown topic (known: {', '.join(TELEMETRY)})")
            return
        try:
            if isinstance(message, model):
                msg = message
            elif isinstance(message, BaseModel):
                self._invalid(topic, f"expected {model.__name__}, got {type(message).__name__}")
                return
            else:
                msg = model.model_validate(message)
            if msg.robot_id != self.robot_id:
                self._invalid(topic, f"robot_id {msg.robot_id!r} is not this robot's ({self.robot_id!r})")
                return
            payload = msg.model_dump_json().encode()
        except (ValidationError, ValueError, TypeError) as exc:
            self._invalid(topic, str(exc).replace("\n", " "))
            return
        try:
            self._publishers[topic].put(payload)
        except Exception as exc:  # zenoh errors: counted, the loop goes on
            if self._counters.add("put_errors") <= 10:
                log.warning("zenoh put on %s failed: %s", topic, exc)
            return
        with self._latest_lock:
            self._latest[topic] = payload
        self._counters.add("published")
        if self._sinks:
            as_dict = json.loads(payload)
            for sink in self._sinks:
                try:
                    sink(topic, as_dict, log_time_ns)
                except Exception as exc:
                    if self._counters.add("sink_errors") <= 10:
                        log.warning("telemetry sink %r failed on %s: %s", sink, topic, exc)

    def _latest_answer(self, topic: str) -> Callable[[zenoh.Query], None]:
        key = telemetry_key(self.robot_id, topic)

        def answer(query: zenoh.Query) -> None:
            with self._latest_lock:
                payload = self._latest.get(topic)
            try:
                if payload is not None:
                    query.reply(key, payload, encoding=_JSON)
            except Exception as exc:
                log.debug("latest-value reply on %s failed: %s", key, exc)
            finally:
                query.drop()

        return answer


# --------------------------------------------------------------------------- commands
def loop_handler(loop: asyncio.AbstractEventLoop, decide: Callable[[OperatorCommand], Decision]) -> Handler:
    """A CommandServer handler that runs ``decide(command)`` on ``loop``'s thread.

    ``decide`` must not block; its Decision is the reply. If the server has given up (timeout)
    before the loop runs it, ``decide`` is skipped.
    """

    def handler(command: OperatorCommand) -> Future[Decision]:
        future: Future[Decision] = Future()

        def run() -> None:
            if not future.set_running_or_notify_cancel():
                return
            try:
                future.set_result(decide(command))
            except BaseException as exc:  # reported to the client as an internal error
                future.set_exception(exc)

        loop.call_soon_threadsafe(run)
        return future

    return handler


class CommandServer:
    """Serves ``robot/<robot_id>/cmd/*`` queries: validate, ask the daemon, reply accepted/rejected.

    enabled False: every command is answered "rejected: commands are disabled" (the daemon's
    handler is never called). timeout: seconds to wait for the daemon's decision.
    on_reply: called (in the server thread) with each ``CommandReply`` sent, e.g. to log it or
    publish an event. on_safety: called (in the server thread) with every stop / estop before
    the daemon is asked, so that they act even when the daemon's loop is late; stop and estop are
    then never answered "rejected" for a timeout: they have acted.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot_id: str,
        policy: GoalPolicy,
        handler: Handler | None,
        *,
        enabled: bool,
        timeout: float = 1.0,
        on_reply: Callable[[CommandReply], None] | None = None,
        on_safety: Callable[[OperatorCommand], None] | None = None,
        backlog: int = 16,
    ) -> None:
        if not valid_robot_id(robot_id):
            raise ValueError(f"robot_id {robot_id!r} is not a plain key chunk")
        if enabled and handler is None:
            raise ValueError("an enabled CommandServer needs a handler")
        if not timeout > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout}")
        self.robot_id = robot_id
        self.policy = policy
        self.enabled = enabled
        self.timeout = timeout
        self._handler = handler
        self._on_reply = on_reply
        self._on_safety = on_safety
        self._counters = _Counters()
        self._queryable = session.declare_queryable(
            f"robot/{robot_id}/cmd/*", zenoh.handlers.RingChannel(backlog)
        )
        # Receive on the channel, not the Queryable: a thread blocked in Queryable.recv() holds
        # the object and undeclare() from another thread then fails ("Already borrowed").
        self._channel = self._queryable.handler
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"commands-{robot_id}", daemon=True)
        self._thread.start()

    def stats(self) -> dict[str, int]:
        """Counters: received, accepted, rejected, invalid, timeouts, handler_errors, reply_errors."""
        return self._counters.snapshot()

    def close(self, timeout: float = 2.0) -> None:
        """Undeclare the queryable and stop the thread. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queryable.undeclare()
        self._thread.join(timeout)

    def __enter__(self) -> CommandServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- server thread
    def _run(self) -> None:
        while True:
            try:
                query = self._channel.recv()
            except Exception:  # "channel is empty and closed" once the queryable is undeclared
                return
            try:
                self._serve(query)
            except Exception:  # never let one query kill the server
                log.exception("command query on %s failed", query.key_expr)
            finally:
                query.drop()

    def _serve(self, query: zenoh.Query) -> None:
        self._counters.add("received")
        name = str(query.key_expr).rsplit("/", 1)[-1]
        payload = query.payload.to_bytes() if query.payload is not None else None
        command: OperatorCommand | None = None
        if not self.enabled:
            decision = Decision.reject("commands are disabled on this robot (zenoh.commands_enabled = false)")
        else:
            checked = validate_command(name, payload, self.policy)
            if isinstance(checked, Decision):
                self._counters.add("invalid")
                decision = checked
            else:
                command = checked
                if checked.malformed:
                    self._counters.add("malformed")
                if checked.name in SAFETY_COMMANDS and self._on_safety is not None:
                    try:
                        self._on_safety(checked)
                    except Exception:
                        log.exception("on_safety hook failed on %s", checked.name)
                decision = self._ask_daemon(checked)
                if not decision.accepted and checked.name in SAFETY_COMMANDS and self._on_safety is not None:
                    decision = Decision.accept(f"{checked.name} taken; the control loop applies it next cycle"
                                               f" ({decision.reason})")
        self._counters.add("accepted" if decision.accepted else "rejected")
        reply = make_reply(self.robot_id, name, decision, command)
        key = command_key(self.robot_id, name) if _PLAIN_CHUNK.match(name) else str(query.key_expr)
        try:
            query.reply(key, reply.model_dump_json().encode(), encoding=_JSON)
        except Exception as exc:
            self._counters.add("reply_errors")
            log.warning("reply to command %r failed: %s", name, exc)
        log.info("command %s from zenoh: %s (%s)", name, reply.status, reply.reason)
        if self._on_reply is not None:
            try:
                self._on_reply(reply)
            except Exception:
                log.exception("on_reply hook failed")

    def _ask_daemon(self, command: OperatorCommand) -> Decision:
        assert self._handler is not None
        try:
            answer = self._handler(command)
            if isinstance(answer, Future):
                future = answer
                try:
                    answer = future.result(self.timeout)
                except FutureTimeout:
                    if future.cancel():
                        self._counters.add("timeouts")
                        return Decision.reject(
                            f"the daemon did not decide within {self.timeout:g} s; command not applied"
                        )
                    # The daemon is deciding right now: its decision is the truth, wait for it.
                    answer = future.result(self.timeout)
        except CancelledError:
            self._counters.add("timeouts")
            return Decision.reject("the daemon cancelled the command; not applied")
        except FutureTimeout:
            self._counters.add("timeouts")
            return Decision.reject("the daemon is not answering; check robot/<id>/state before retrying")
        except Exception as exc:
            self._counters.add("handler_errors")
            log.exception("command handler failed on %s", command.name)
            return Decision.reject(f"internal error in the daemon: {type(exc).__name__}")
        if not isinstance(answer, Decision):
            self._counters.add("handler_errors")
            return Decision.reject(f"internal error: handler returned {type(answer).__name__}, not a Decision")
        return answer


# --------------------------------------------------------------------------- client side
def send_command(
    session: zenoh.Session,
    robot_id: str,
    name: str,
    payload: Mapping[str, Any] | None = None,
    timeout: float = 2.0,
) -> CommandReply | None:
    """Send one command and return the robot's reply; None when nobody answered within ``timeout``.

    An ACL that denies the command looks the same as no daemon: no reply.
    """
    body = json.dumps(dict(payload or {}), allow_nan=False).encode()
    for reply in session.get(command_key(robot_id, name), payload=body, encoding=_JSON, timeout=timeout):
        if reply.ok is None:
            continue  # a timeout or error reply from zenoh itself
        try:
            return CommandReply.model_validate_json(reply.ok.payload.to_bytes())
        except ValidationError as exc:
            log.warning("unreadable command reply: %s", exc)
    return None


def fetch_latest(session: zenoh.Session, robot_id: str, topic: str, timeout: float = 2.0) -> dict[str, Any] | None:
    """The newest message of ``topic`` from the robot's latest-value queryable; None if none came.
    Every queryable is asked and no reply is consolidated away: a reply that is not a valid
    message (e.g. from a queryable of this session's own) cannot hide the robot's."""
    replies = session.get(
        telemetry_key(robot_id, topic), target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE,
        timeout=timeout,
    )
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            return TELEMETRY[topic].model_validate_json(reply.ok.payload.to_bytes()).model_dump(mode="json")
        except ValidationError as exc:
            log.warning("unreadable %s message: %s", topic, exc)
    return None


__all__ = [
    "CommandServer",
    "Handler",
    "Sink",
    "TelemetryPublisher",
    "ZenohConfigError",
    "ZenohLinkError",
    "fetch_latest",
    "loop_handler",
    "open_client",
    "open_session",
    "send_command",
]
