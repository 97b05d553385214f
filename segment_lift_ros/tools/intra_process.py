"""Intra-process delivery for nodes composed in one process (what rclcpp calls intra-process
communication): a message published by one node of the process reaches the other nodes of the
process as the same Python object, without serialising, the DDS round trip and an executor
dispatch per subscriber; DDS still carries it to every other process.

Why: in one process a DDS hop costs about 50-100 µs here (take, convert to a Python message,
dispatch); the loop has about 15 of them per step, more than the nodes' own computation.

What is routed: a topic with at least one publisher and one subscription in the process,
where the subscription is volatile (a latched topic keeps its DDS semantics for late joiners)
and hands its callback the message: a plain subscription whose callback takes only the
message, or a raw one made by ``nodes._runtime.bounded_subscription`` (size check, then
deserialise), whose message callback is called directly (a message from a node of this
process needs neither check). Such a subscription is taken out of its node's executor list
but kept alive, so it still counts in the graph (``get_subscription_count`` /
``get_publisher_count`` and discovery see it as before); its DDS copy is never taken, and a
volatile publisher whose only matched readers are such hidden ones, or that has none at all,
skips the DDS write (a reader in another process, e.g. the recorder or ``ros2 topic echo``,
turns it back on as soon as it matches). Consequence, by design: a subscriber in the
container hears the container's own publisher of that topic, not another process publishing
the same topic.

Order: deliveries are queued first in, first out (the order DDS would deliver them) and run
by :meth:`IntraProcessBus.drain` from the container's spin loop, never nested inside the
publishing callback. A publisher must not modify a message after publishing it (as with
rclcpp's unique_ptr publish); the loop nodes build a new message per publish.

DDS writes of a chain come after it: a message wanted by another process and published while
a chain runs or is queued (by a callback the bus runs, or after the first message of the
executor callback that starts the chain: the plant's tick publishes its measurement, then
its true displacement and pressures) is written when the drain ends (the chain is done, or
its time is up), in publish order, so the loop's next message in the process does not wait
for the conversion and write of this one (50-150 µs each on the 2-core machines, eight of
them a step with the recorder on). A publish with no chain queued is written at once, and so
is the message that starts a chain unless the bus is built with ``hold_chain_start`` (the
composed loop: its measurement then reaches other processes after the step's valve command,
about 1 ms later, and the valve command 0.25-0.35 ms sooner; a process whose chain continues
in other processes, such as the separate plant beside ``loop_timing``, must not hold it). A
service's answer may reach a client before what its callback published after starting a
chain (DDS never ordered the two: they are different writers).
"""
from __future__ import annotations

import time
from collections import deque
from typing import Iterable

from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy
from rclpy.subscription import Subscription

class _Route:
    """The in-process subscribers of one publisher."""

    __slots__ = ('callbacks', 'local', 'always')

    def __init__(self, always: bool) -> None:
        self.callbacks: list = []
        self.local = 0            # hidden DDS readers of the topic (they match this writer)
        self.always = always      # a latched writer always publishes (late joiners)


_ROUTES: dict[int, _Route] = {}    # id(publisher) -> its route
_QUEUE: deque = deque()
_DEFERRED: list = []               # (publisher, message): DDS writes held until the drain ends
_DRAINING = [False]                # whether the bus is running a delivery now
_HOLD_CHAIN_START = [False]        # hold the write of the message that starts a chain too
_original_publish = Publisher.publish


def _publish(self: Publisher, msg) -> None:
    route = _ROUTES.get(id(self))
    if route is None or isinstance(msg, bytes):
        _original_publish(self, msg)
        return
    # a chain runs or is queued (or this message starts one, where the bus holds that too)
    hold = _DRAINING[0] or bool(_QUEUE) or (_HOLD_CHAIN_START[0] and bool(route.callbacks))
    for callback in route.callbacks:
        _QUEUE.append((callback, msg))
    # DDS only when a reader outside this container listens: the hidden readers are
    # matched but never read, so with no one else a DDS write would only be thrown away.
    if route.always or self.get_subscription_count() > route.local:
        if hold:
            _DEFERRED.append((self, msg))
        else:
            _original_publish(self, msg)


WRITE_FAILURES: dict = {'count': 0, 'last': ''}    # held writes that raised (e.g. at shutdown)


def write_failures_since(seen: int) -> tuple[int, str]:
    """The held DDS writes that raised so far, and the warning for those after the first
    ``seen`` (empty when there are none): what the composed process logs as they happen
    (``tools.single_process``; only the copies for other processes were lost, the process's
    own nodes had the message already)."""
    count = WRITE_FAILURES['count']
    if count <= seen:
        return count, ''
    return count, (f'{count - seen} held DDS write(s) failed ({count} so far), the last: '
                   f'{WRITE_FAILURES["last"]}')


def _write_deferred() -> None:
    """The DDS writes held back, in publish order; one that raises is counted in
    ``WRITE_FAILURES`` and the rest are still written."""
    while _DEFERRED:
        batch = _DEFERRED[:]
        _DEFERRED.clear()
        for publisher, msg in batch:
            try:
                _original_publish(publisher, msg)
            except Exception as err:  # noqa: BLE001 - the other writes still go out
                WRITE_FAILURES['count'] += 1
                WRITE_FAILURES['last'] = f'{publisher.topic_name}: {err}'


def install() -> None:
    """Route ``Publisher.publish`` through the bus (idempotent). Call before building the
    nodes: a node may keep ``publisher.publish`` as a bound method from its constructor."""
    Publisher.publish = _publish


def message_callback(subscription: Subscription):
    """The callback that takes the message object, or None (a raw or message-info one)."""
    if subscription.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
        return None
    callback = subscription.callback
    if not subscription.raw:
        if subscription._callback_type == Subscription.CallbackType.MessageOnly:
            return callback
        return None
    inner = getattr(callback, 'message_callback', None)
    if inner is None and getattr(callback, '__qualname__', '').startswith(
            'bounded_subscription.'):
        cells = dict(zip(callback.__code__.co_freevars,
                         (cell.cell_contents for cell in callback.__closure__ or ())))
        inner = cells.get('callback')
    return inner if callable(inner) else None


class IntraProcessBus:
    """Routes the topics the given nodes both publish and subscribe; see the module text."""

    def __init__(self, nodes: Iterable, hold_chain_start: bool = False) -> None:
        if Publisher.publish is not _publish:
            raise RuntimeError('intra_process.install() must run before the nodes are built')
        nodes = list(nodes)
        publishers: dict[str, list[Publisher]] = {}
        for node in nodes:
            for publisher in node.publishers:
                publishers.setdefault(publisher.topic_name, []).append(publisher)
        self.hidden: list[tuple[object, Subscription]] = []
        self.routes: dict[str, int] = {}          # topic -> number of routed subscriptions
        for node in nodes:
            for subscription in list(node.subscriptions):
                topic = subscription.topic_name
                pubs = [p for p in publishers.get(topic, ())
                        if p.msg_type is subscription.msg_type]
                callback = message_callback(subscription) if pubs else None
                if callback is None:
                    continue
                node._subscriptions.remove(subscription)   # the executor never takes it
                self.hidden.append((node, subscription))
                self.routes[topic] = self.routes.get(topic, 0) + 1
                for publisher in pubs:
                    route = _ROUTES.get(id(publisher))
                    if route is None:
                        route = _ROUTES[id(publisher)] = _Route(
                            publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)
                    route.callbacks.append(callback)
                    route.local += 1
        self._publishers = [p for pubs in publishers.values() for p in pubs]
        for publisher in self._publishers:
            # unrouted too: a volatile message no reader has matched is not written
            # (DDS would drop it; converting it for the write is the cost)
            if id(publisher) not in _ROUTES:
                _ROUTES[id(publisher)] = _Route(
                    publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL)
        self.delivered = 0
        _HOLD_CHAIN_START[0] = bool(hold_chain_start)

    @property
    def pending(self) -> bool:
        return bool(_QUEUE)

    def drain(self, until: float | None = None) -> int:
        """Run the queued deliveries (first in, first out); with ``until``
        (``time.perf_counter()`` s) none after that time (the one running then completes);
        then the DDS writes the deliveries published (module text); return how many ran."""
        done = 0
        _DRAINING[0] = True
        try:
            while _QUEUE:
                callback, msg = _QUEUE.popleft()
                callback(msg)
                done += 1
                if until is not None and time.perf_counter() >= until:
                    break
        finally:
            _DRAINING[0] = False
            self.delivered += done
            _write_deferred()
        return done

    def close(self) -> None:
        """Unroute and destroy the hidden subscriptions (before the nodes are destroyed)."""
        for publisher in self._publishers:
            _ROUTES.pop(id(publisher), None)
        _QUEUE.clear()
        _HOLD_CHAIN_START[0] = False
        _write_deferred()                 # what the last step published still goes out
        for node, subscription in self.hidden:
            node._subscriptions.append(subscription)      # destroy_node() destroys it
        self.hidden.clear()
