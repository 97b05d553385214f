"""The recorder node's rclpy wiring beyond discovery: the callback of a recording subscription
(with the progress republish of the pace source), the shutdown drain of the DDS queues and
logging that still works after the context shut down. The bag itself is
``bagio.recording.RecordingWriter``."""
from __future__ import annotations

from collections.abc import Callable

from std_msgs.msg import Header

from ..bagio import msgdefs
from ..contract import ns_to_stamp


def recording_callback(name: str, write: Callable, now: Callable,
                       progress: Callable | None = None) -> Callable[[bytes], None]:
    """The raw callback of topic ``name``: ``write(name, log time ns, bytes)``, log time =
    ``now().nanoseconds`` of the node clock at reception. With ``progress`` (the pace
    source's publish) each message's header stamp is also republished as a progress
    ``Header``, after the write: a lockstep plant pacing on it steps only once the recorder
    has taken the step."""
    if progress is None:
        return lambda data: write(name, now().nanoseconds, data)

    def on_progress_source(data: bytes) -> None:
        write(name, now().nanoseconds, data)
        stamp = msgdefs.header_stamp_ns(data)
        if stamp is not None:
            progress(Header(stamp=ns_to_stamp(stamp)))
    return on_progress_source


def drain(subscriptions: dict, depth: int, write: Callable) -> int:
    """Hand what the DDS queues still hold (delivered, not yet called back) to each
    subscription's callback; returns the count. A shutdown stops the executor with such
    messages already acknowledged. At most ``depth + 1`` per topic (keep-last ``depth``);
    when the callback fails (the clock is unusable after shutdown) the bytes go to
    ``write(name, 0, bytes)``."""
    count = 0
    for name, sub in subscriptions.items():
        for _ in range(depth + 1):
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:  # noqa: BLE001 - handle gone or context shut down
                break
            if taken is None:
                break
            try:
                sub.callback(taken[0])
            except Exception:  # noqa: BLE001 - clock unusable after shutdown
                write(name, 0, taken[0])
            count += 1
    return count


def log(node, level: str, text: str) -> None:
    """``node``'s logger at ``level``; stdout, as ``[recorder]``, once logging is gone."""
    try:
        getattr(node.get_logger(), level)(text)
    except Exception:  # noqa: BLE001 - logging after the context shut down
        print(f'[recorder] {text}', flush=True)
