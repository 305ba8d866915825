"""Publications held in their order and sent by a thread of their own while the caller computes.

The flight node (:mod:`flap_ros.nodes.flight`) publishes about 60 messages a stroke; rclpy's and Fast DDS's write
of each holds the GIL, and together with building the messages (encoding the samples, each wing's wrench) they take
about as long as the stroke's compiled integration, which releases the GIL (``_integrate_kernel``, ``nogil``).
:class:`DeferredPublishing` lets the two overlap: the node's publishers are wrapped (:meth:`DeferredPublishing.wrap`),
every ``publish`` only appends the message to a queue (:meth:`~DeferredPublishing.put_call`: a function that builds
messages, called by the sender in its place), and :meth:`DeferredPublishing.during` hands the queue to the sender
thread and runs the next stroke in the caller meanwhile. Nothing else changes: every message goes out once, on its
own publisher, in the order it was published, the bytes or message object as given (an object is not copied: the
callers build a new one for each publication); only later in wall time, by at most one stroke's computation.

The GIL decides who runs: the sender publishes while the caller is in code that released it (the kernel), and
the caller, back in Python, waits (:attr:`DeferredPublishing.wait_s`) until the sender has sent what it was
handed. Handed over earlier (:meth:`~DeferredPublishing.start` before the caller's own Python work), the sender
takes the GIL from that work instead: measured slower, which is why the flight node hands over at the integration.
An error of the sender (e.g. the context shut down by a signal) is raised in the caller at the next
:meth:`~DeferredPublishing.during`, :meth:`~DeferredPublishing.wait` or :meth:`~DeferredPublishing.flush`.
"""
from __future__ import annotations

import contextlib
import threading
import time
from typing import Any, Callable

__all__ = ["DeferredPublisher", "DeferredPublishing", "send"]


class DeferredPublisher:
    """An rclpy publisher whose :meth:`publish` queues on a :class:`DeferredPublishing`; every other attribute is
    the publisher's own (``topic_name``, ``get_subscription_count``, ``wait_for_all_acked``, ...)."""

    __slots__ = ("publisher", "_queue")

    def __init__(self, publisher, sending: "DeferredPublishing"):
        self.publisher = publisher
        self._queue = sending._queue

    def publish(self, msg) -> None:
        """Queue ``msg`` (a message of the publisher's type or its serialized bytes)."""
        self._queue.append((self.publisher, msg))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.publisher, name)


def send(items: list) -> int:
    """Publish ``items`` ``[(publisher, message or bytes)]`` in their order, each publisher's handle entered once
    (``Publisher.publish`` enters it again for every message); an item ``(None, (fn, args))`` stands for the items
    ``fn(*args)`` returns (:meth:`DeferredPublishing.put_call`). Returns the messages sent."""
    sent = 0
    with contextlib.ExitStack() as stack:
        raw = {}
        for pub, msg in items:
            if pub is None:
                fn, args = msg
                sent += send(fn(*args))
                continue
            if pub not in raw:
                stack.enter_context(pub.handle)
                raw[pub] = pub.handle.publish_raw
            if isinstance(msg, bytes):
                raw[pub](msg)
            else:
                pub.publish(msg)
            sent += 1
    return sent


class DeferredPublishing:
    """The queue of a node's deferred publications and the thread that sends them (module docstring)."""

    def __init__(self):
        self._queue: list = []
        self._batch: list = []
        self._error: BaseException | None = None
        # two C locks used as binary semaphores (held = nothing to do): a waiter blocks in C, without the GIL
        self._go = threading.Lock()
        self._go.acquire()
        self._done = threading.Lock()
        self._done.acquire()
        self._busy = False
        self._closed = False
        #: wall time the caller waited for the sender after its own work (:meth:`during`), s
        self.wait_s = 0.0
        #: messages sent so far
        self.sent = 0
        self._thread = threading.Thread(target=self._loop, name="flap_ros-deferred-publishing", daemon=True)
        self._thread.start()

    def wrap(self, publisher) -> DeferredPublisher:
        """``publisher`` with its publications queued here."""
        return DeferredPublisher(publisher, self)

    def put_many(self, items) -> None:
        """Queue ``[(rclpy publisher, message or bytes)]`` in their order (a burst of samples)."""
        self._queue.extend(items)

    def put_call(self, fn: Callable, *args) -> None:
        """Queue the messages ``fn(*args)`` will return (``[(rclpy publisher, message or bytes)]``): built by the
        sender when it gets there (e.g. encoded from arrays the caller no longer changes), sent in their place."""
        self._queue.append((None, (fn, args)))

    @property
    def pending(self) -> int:
        """Entries queued and not handed to the sender yet (a :meth:`put_call` counts one)."""
        return len(self._queue)

    def start(self) -> None:
        """Hand what is queued to the sender thread, which sends it as soon as it gets the GIL (while this thread
        is in code that released it); :meth:`wait` before the next :meth:`start`. Started early (before the work
        that releases the GIL), the thread's wake-up overlaps this thread's own work."""
        self._raise()
        if self._closed:
            raise RuntimeError("DeferredPublishing.start: closed (its sender thread has stopped)")
        if self._busy:
            raise RuntimeError("DeferredPublishing.start: the previous batch is still being sent (wait() first)")
        if self._queue:
            self._batch, self._queue[:] = list(self._queue), []
            self._busy = True
            self._go.release()

    def wait(self) -> None:
        """Until the sender has sent what :meth:`start` handed it (its error raised here)."""
        self._join()
        self._raise()

    def _join(self) -> None:
        if self._busy:
            t0 = time.monotonic()
            self._done.acquire()
            self.wait_s += time.monotonic() - t0
            self._busy = False

    def during(self, fn: Callable, *args):
        """Send what is queued from the sender thread while ``fn(*args)`` runs here; returns its result once both
        are done (``fn``'s exception first, then the sender's)."""
        self.start()
        try:
            result = fn(*args)
        finally:
            self._join()
        self._raise()
        return result

    def flush(self) -> None:
        """Send what is queued now, from the calling thread (after what the sender was handed)."""
        self.wait()
        items, self._queue[:] = list(self._queue), []
        if items:
            self.sent += send(items)

    def close(self) -> None:
        """Stop the sender thread (what is queued is not sent: :meth:`flush` first)."""
        if not self._closed:
            self._join()                    # let the sender finish its batch (its error is dropped: closing)
            self._closed = True
            self._go.release()
            self._thread.join(timeout=5.0)

    def _raise(self) -> None:
        if self._error is not None:
            err, self._error = self._error, None
            raise err

    def _loop(self) -> None:
        while True:
            self._go.acquire()
            if self._closed:
                return
            items, self._batch = self._batch, []
            try:
                self.sent += send(items)
            except BaseException as exc:  # noqa: BLE001 - handed to the caller (module docstring)
                self._error = exc
            finally:
                self._done.release()
