"""The LCM transport of both sides: LCM's own Python binding, with queues sized for bursts.

Drake's ``DrakeLcm`` keeps one pending message per subscription and its Python binding cannot
change that: of a burst of messages that arrive between two ticks, only one survives. The
reference LCM library (the PyPI ``lcm`` package, which also carries ``lcm-gen`` and
``lcm-logger``) lets a subscription queue ``lcm.queue_capacity`` messages. :class:`Transport`
wraps it: every received message is kept with its arrival time (``time.perf_counter``) in an
:class:`Inbox` until the loop takes it, so a side can use it or count why not.
"""

import logging
import shutil
import subprocess
import time

import lcm as lcm_lib

_log = logging.getLogger(__name__)


class Inbox:
    """The messages of one channel received since they were last taken: ``(bytes, arrival_s)``."""

    def __init__(self):
        self.messages = []

    def _receive(self, _channel, data) -> None:
        self.messages.append((data, time.perf_counter()))

    def take(self) -> list:
        """The messages received so far, oldest first; the inbox is empty afterwards."""
        taken, self.messages = self.messages, []
        return taken

    def __len__(self) -> int:
        return len(self.messages)


class Transport:
    """One LCM instance (``url``) with :class:`Inbox` subscriptions.

    ``memq://`` delivers within one process: the robot and the controller of a test share one
    ``Transport``.
    """

    def __init__(self, url: str, queue_capacity: int = 256, *, spin: bool = False):
        self.url = url
        #: :meth:`handle_until` polls without sleeping (a core kept awake answers sooner).
        self.spin = bool(spin)
        self.queue_capacity = int(queue_capacity)
        self._lcm = lcm_lib.LCM(url)
        self._subscriptions = []  # kept with the instance they belong to

    def subscribe(self, channel: str) -> Inbox:
        inbox = Inbox()
        subscription = self._lcm.subscribe(channel, inbox._receive)
        subscription.set_queue_capacity(self.queue_capacity)
        self._subscriptions.append(subscription)
        return inbox

    def publish(self, channel: str, data: bytes) -> None:
        self._lcm.publish(channel, data)

    def handle(self, timeout_s: float = 0.0) -> int:
        """Dispatches the messages that are waiting, waiting up to ``timeout_s`` for the first;
        returns how many were dispatched."""
        count = 0
        wait_ms = max(0, int(timeout_s * 1e3))
        while self._lcm.handle_timeout(wait_ms if count == 0 else 0) > 0:
            count += 1
        return count

    def handle_until(self, deadline_s: float, done=lambda: False) -> None:
        """Dispatches messages until ``time.perf_counter() >= deadline_s`` or ``done()``."""
        while not done():
            remaining = deadline_s - time.perf_counter()
            if remaining <= 0:
                return
            if self.spin:
                self.handle(0.0)
                continue
            # handle_timeout takes whole milliseconds: sleep off the last fraction.
            if remaining < 1e-3:
                time.sleep(remaining)
                self.handle(0.0)
                return
            self.handle(min(remaining, 0.05) - 0.5e-3)


def multicast_loopback_ok(transport: Transport, timeout_s: float = 0.5) -> bool:
    """True if a message published on ``transport`` comes back to this process within
    ``timeout_s``. Where a host has no multicast route, ``udpm://`` publishes into nothing; this
    probe detects it."""
    channel = f"AFC_LCM_PROBE_{id(transport)}_{time.monotonic_ns()}"
    inbox = transport.subscribe(channel)
    transport.publish(channel, b"probe")
    transport.handle_until(time.perf_counter() + timeout_s, done=lambda: len(inbox) > 0)
    return len(inbox) > 0


def make_transport(config, *, spin: bool = False) -> Transport:
    """The transport of an ``lcm`` scenario section (``spin``: see :class:`Transport`); warns (and says how to fix it) when
    multicast does not come back to this host."""
    transport = Transport(config.url, config.queue_capacity, spin=spin)
    if config.url.startswith("udpm://") and not multicast_loopback_ok(transport):
        route = subprocess.run(["ip", "route", "get", "239.255.76.67"], capture_output=True, text=True, check=False)
        _log.warning(
            "LCM %s: a probe message did not come back within 0.5 s; this host probably has no "
            "multicast route (`ip route get 239.255.76.67`: %s). Messages go nowhere. On a robot "
            "computer add one, e.g. `sudo ip route add 224.0.0.0/4 dev lo` for loopback.",
            config.url, (route.stdout or route.stderr).strip() or "no answer",
        )
    return transport


def private_network_prefix(url: str):
    """How to run programs that talk on ``url`` on this host: ``[]`` if its multicast comes back,
    else a command prefix that runs them inside a private user and network namespace with
    loopback up and a multicast route on it (``unshare -rn``: no privileges, the host's network
    untouched), else None (neither works here)."""
    if multicast_loopback_ok(Transport(url)):
        return []
    if shutil.which("unshare") and shutil.which("ip"):
        if subprocess.run(["unshare", "-rn", "true"], capture_output=True, check=False).returncode == 0:
            return ["unshare", "-rn", "sh", "-c", 'ip link set lo up && ip route add 224.0.0.0/4 dev lo && "$0" "$@"']
    return None
