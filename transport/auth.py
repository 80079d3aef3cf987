"""Authenticated messages: a keyed-BLAKE2b envelope around every payload, checked before use.

:class:`AuthenticatedTransport` wraps any :class:`~transport.base.Transport`. Every payload
it publishes goes out inside an envelope; every delivery it receives is checked, in this
order, before anything above it sees a byte of the payload:

1. size: shorter than an envelope, or longer than ``max_payload_bytes`` plus the envelope
   (``oversized``; no MAC is computed over an oversized payload);
2. version and tag: keyed BLAKE2b-256 (RFC 7693's MAC mode), under the run key, of the key
   expression, the header, the sender's tick (the transport's ``sent_tick``) and the
   payload (``unauthenticated``: a client without the run key can publish, nothing it
   publishes is used);
3. sender: the envelope's sender must be the UAV the key names (``keys.sender_of``; 0 for
   world keys) (``sender-mismatch``);
4. freshness, per concrete key: ``(epoch, counter)`` strictly increasing (``replay``: a
   recorded message played again, or a copy of an older epoch's), and no implausible jump:
   an epoch more than :data:`MAX_EPOCH_AHEAD_NS` ahead of this host's clock, or a counter more
   than :data:`MAX_COUNTER_STEP` beyond the last one of its epoch (``implausible``);
5. rate, per concrete key (one key has one sender): at most ``max_per_tick`` messages per
   sender tick (``sent_tick``), and at most ``max_untimed_per_s`` per second of this host's
   clock for messages without a tick (join requests) (``rate``).

A message failing a check is dropped and counted by reason (:meth:`rejected_counts`);
nothing else happens (no exception, no log line per message, nothing decoded). Checks 1-2
need no state: over Zenoh they run on the subscriber's receive thread
(:meth:`~transport.base.Transport.subscribe_screened`), so what fails them never reaches
the event loop; size and version byte (:meth:`AuthenticatedTransport.prescreen`) before the
sample's key or tick is even read, so junk costs a copy and a comparison and only a
well-formed envelope costs a MAC -- once per process: a message equal in key, tick and every
byte to one verified recently is not verified again (:class:`Signer`), right or wrong. Checks 3-5 run on
the loop.

Wire layout of one envelope (integers big-endian), then the payload::

    offset  size  field
    0       1     version (2)
    1       4     sender: the UAV named by the key, 0 for a world key
    5       8     epoch: the publishing process's incarnation -- its Signer's creation
                  time, ns since the Unix epoch (a restarted process starts a newer epoch)
    13      8     counter: 1, 2, 3, ... per key within an epoch
    21      32    tag: BLAKE2b-256(key=run key; DOMAIN | key | 0x00 | bytes 0..20 | tick | payload)

``tick`` is 9 bytes: 0x01 and the sender tick as 8 bytes little-endian signed, or nine 0x00
without one. The sender tick stays the transport's own (the Zenoh attachment); the tag
binds it, so a copy with a moved tick fails the check.

Version 1 of this envelope (same layout) used HMAC-SHA256 for the tag; version 2's keyed
BLAKE2b is a MAC by design and costs about half as much in CPython (1.7 against 4.0 us for
a 250-byte message, 3.4 against 5.1 us for 1.1 kB, measured on this project's machine): a
receiver spends one per well-formed envelope, a flood's included. A version-1 envelope is
rejected (``unauthenticated``): every process of a run runs the same code.

The run key (:class:`RunKey`, 32 random bytes) is created once per run by whoever starts
it and handed to the other processes out of band (an environment variable or a 0600 file,
:func:`load_run_key`); it is never published. Liveliness tokens carry no payload and pass
unchecked: the world admits a token's incarnation only after an authenticated join.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
import struct
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

from transport.base import Delivery, DeliveryCallback, LivelinessCallback, Subscription, Transport
from transport.base import LinkCounters
from transport.keys import sender_of

__all__ = [
    "AUTH_REJECT_REASONS",
    "ENVELOPE_BYTES",
    "RUN_KEY_ENV",
    "AuthenticatedTransport",
    "RunKey",
    "RunKeyError",
    "Signer",
    "load_run_key",
]

VERSION = 2
DOMAIN = b"swarm-async/auth/v2\x00"
_HEAD = struct.Struct(">BIQQ")
HEADER_BYTES = _HEAD.size  # 21
TAG_BYTES = 32
ENVELOPE_BYTES = HEADER_BYTES + TAG_BYTES
"""Bytes an envelope adds to every payload."""

#: an epoch further ahead of the receiver's clock than this is implausible (ns): hosts of a
#: run keep their clocks within minutes of each other
MAX_EPOCH_AHEAD_NS = 3600 * 10**9
#: a counter further beyond the last one of its epoch is implausible (messages on one key)
MAX_COUNTER_STEP = 1 << 24
#: default bound on messages accepted per key and sender tick (a UAV sends one prediction
#: and one control per tick, the world one state per UAV and tick, and again at a rejoin)
DEFAULT_MAX_PER_TICK = 8
#: default bound on messages without a sender tick (join requests, welcomes) per key and
#: second of the receiver's clock (an agent repeats its join request every 0.2 s)
DEFAULT_MAX_UNTIMED_PER_S = 50

#: messages a process remembers as verified (:class:`Signer`): a few ticks of a large
#: run's traffic (a UAV-tick brings about one prediction per other UAV)
VERIFIED_MEMORY = 4096

#: the reasons this layer rejects a message for (see module docstring)
AUTH_REJECT_REASONS = ("oversized", "unauthenticated", "sender-mismatch", "replay",
                       "implausible", "rate")

RUN_KEY_ENV = "SWARM_RUN_KEY"
"""Environment variable holding the run key as 64 hex digits."""

_NO_TICK = bytes(9)


# --------------------------------------------------------------------------- the key


class RunKeyError(ValueError):
    """A run key that cannot be used (missing, malformed, a file others can read)."""


@dataclass(frozen=True, repr=False)
class RunKey:
    """The secret of one run: 32 bytes. ``repr`` never shows it."""

    secret: bytes

    def __post_init__(self) -> None:
        if not isinstance(self.secret, bytes) or len(self.secret) != 32:
            raise RunKeyError("a run key is 32 bytes (64 hex digits)")

    def __repr__(self) -> str:
        return "RunKey(<secret>)"

    @classmethod
    def generate(cls) -> RunKey:
        """A new random key (``secrets``: a security secret, not a simulation draw)."""
        return cls(secrets.token_bytes(32))

    @classmethod
    def from_hex(cls, text: str, *, source: str = "run key") -> RunKey:
        """Parse 64 hex digits (surrounding white space ignored); RunKeyError naming ``source``."""
        try:
            secret = bytes.fromhex(text.strip())
        except ValueError:
            raise RunKeyError(f"{source}: not hexadecimal (expected 64 hex digits)") from None
        if len(secret) != 32:
            raise RunKeyError(f"{source}: {len(secret)} bytes, expected 32 (64 hex digits)")
        return cls(secret)

    def hex(self) -> str:
        return self.secret.hex()

    def write(self, path: Path) -> Path:
        """Write the key to a new file ``path`` readable by its owner only (0600)."""
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(self.hex() + "\n")
        return path

    @classmethod
    def read(cls, path: Path) -> RunKey:
        """Read a key file; RunKeyError if missing, malformed, or readable by others."""
        try:
            mode = path.stat().st_mode
            text = path.read_text(encoding="ascii", errors="replace")
        except OSError as exc:
            raise RunKeyError(f"--run-key-file {path}: {exc.strerror}") from None
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise RunKeyError(f"--run-key-file {path}: readable by others (mode "
                              f"{stat.S_IMODE(mode):04o}); chmod 600 it")
        return cls.from_hex(text, source=f"--run-key-file {path}")


def load_run_key(path: Path | None = None, env: Mapping[str, str] | None = None) -> RunKey | None:
    """The run key given to this process: the file ``path`` if given, else the environment
    variable :data:`RUN_KEY_ENV`, else None. RunKeyError if the one given is unusable."""
    if path is not None:
        return RunKey.read(path)
    text = (os.environ if env is None else env).get(RUN_KEY_ENV)
    if text is None or not text.strip():
        return None
    return RunKey.from_hex(text, source=RUN_KEY_ENV)


# --------------------------------------------------------------------------- sealing


def _mac(secret: bytes, message: bytes) -> bytes:
    """The tag of ``message`` under ``secret``: keyed BLAKE2b, 32 bytes."""
    return hashlib.blake2b(message, key=secret, digest_size=TAG_BYTES).digest()


def _tick_bytes(sent_tick: int | None) -> bytes:
    if sent_tick is None:
        return _NO_TICK
    return b"\x01" + int(sent_tick).to_bytes(8, "little", signed=True)


class Signer:
    """Seals the payloads one process publishes: the run key, this process's epoch and a
    counter per key; and remembers the verdicts on the messages this process verified last
    (:data:`VERIFIED_MEMORY` of them). Share one per process: its transports then never
    reuse a counter, and a message that several of its receivers get (every UAV of a
    process hears every prediction, and every copy of a flood) costs one MAC, not one
    per receiver."""

    def __init__(self, key: RunKey, *, epoch: int | None = None) -> None:
        self.key = key
        self.epoch = time.time_ns() if epoch is None else int(epoch)
        if not 0 <= self.epoch < 2**64:
            raise ValueError(f"epoch must fit in 64 unsigned bits, got {self.epoch}")
        self._counters: dict[str, int] = {}
        self._prefixes: dict[str, bytes] = {}
        #: (key, sent tick, envelope and payload) of messages verified -> tag right
        self.verified: dict[tuple[str, int | None, bytes], bool] = {}

    def prefix(self, key: str) -> bytes:
        """``DOMAIN | key | 0x00``: what the tag covers first (cached per key)."""
        p = self._prefixes.get(key)
        if p is None:
            p = self._prefixes[key] = DOMAIN + key.encode("utf-8") + b"\x00"
        return p

    def seal(self, key: str, payload: bytes, sent_tick: int | None) -> bytes:
        """The envelope and ``payload`` as published on ``key``."""
        counter = self._counters.get(key, 0) + 1
        self._counters[key] = counter
        head = _HEAD.pack(VERSION, sender_of(key) or 0, self.epoch, counter)
        tag = _mac(self.key.secret,
                   b"".join((self.prefix(key), head, _tick_bytes(sent_tick), payload)))
        return b"".join((head, tag, payload))


# --------------------------------------------------------------------------- checking


class _KeyState:
    """What one receiver remembers of one concrete key."""

    __slots__ = ("epoch", "counter", "tick", "in_tick", "second", "in_second")

    def __init__(self) -> None:
        self.epoch = -1
        self.counter = 0
        self.tick: int | None = None  # newest sender tick seen
        self.in_tick = 0  # messages accepted for it
        self.second = -1  # receiver clock second of the untimed bucket
        self.in_second = 0


class _AuthSubscription:
    """One subscription and what it remembers of each key it received on (two
    subscriptions each receive every message once: their freshness is counted apart)."""

    __slots__ = ("inner", "closed", "keys", "_owner")

    def __init__(self, owner: dict[int, _AuthSubscription]) -> None:
        self.inner: Subscription | None = None
        self.closed = False
        self.keys: dict[str, _KeyState] = {}
        self._owner = owner

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._owner.pop(id(self), None)
            if self.inner is not None:
                self.inner.close()


class AuthenticatedTransport(Transport):
    """Wraps any Transport: seals what is published, checks what is received (see module
    docstring). ``signer``: this process's (share it between the transports of one process);
    ``max_payload_bytes``: the largest payload accepted (None: no bound here); closing
    this transport closes the inner one unless ``close_inner=False``.

    The agent-facing extension points pass through to the inner transport; arrivals are
    told for checked deliveries only, and :meth:`rejected_counts` counts the drops by
    reason."""

    def __init__(
        self,
        inner: Transport,
        signer: Signer,
        *,
        max_payload_bytes: int | None = None,
        max_per_tick: int = DEFAULT_MAX_PER_TICK,
        max_untimed_per_s: int = DEFAULT_MAX_UNTIMED_PER_S,
        close_inner: bool = True,
    ) -> None:
        if max_per_tick < 1 or max_untimed_per_s < 1:
            raise ValueError("max_per_tick and max_untimed_per_s must be >= 1")
        self._inner = inner
        self.signer = signer
        self._secret = signer.key.secret
        self._max_bytes = None if max_payload_bytes is None else max_payload_bytes + ENVELOPE_BYTES
        self.max_per_tick = max_per_tick
        self.max_untimed_per_s = max_untimed_per_s
        self._close_inner = close_inner
        self._subs: dict[int, _AuthSubscription] = {}
        self.rejected: Counter[str] = Counter()  # by reason; written by receive threads too
        self._lock = threading.Lock()
        self._rejection_watchers: tuple[Callable[[str], None], ...] = ()
        self.accepted = 0

    @property
    def inner(self) -> Transport:
        return self._inner

    # -- the check ----------------------------------------------------------------------

    def prescreen(self, data: bytes) -> bool:
        """Check 1 and the version byte, on the bytes alone (no key, no tick): the first
        thing a receive thread runs on a sample. Stateless and thread-safe; a failure is
        counted."""
        n = len(data)
        if n >= ENVELOPE_BYTES and data[0] == VERSION and (self._max_bytes is None
                                                           or n <= self._max_bytes):
            return True
        self._count("oversized" if self._max_bytes is not None and n > self._max_bytes
                    else "unauthenticated")
        return False

    def screen_tag(self, key: str, data: bytes, sent_tick: int | None) -> bool:
        """Check 2's tag of an envelope that passed :meth:`prescreen`; thread-safe; a
        failure is counted. A message equal in key, tick and every byte to one this
        process's signer verified recently gets the same verdict without a second MAC
        (the same bytes have the same tag; freshness is still checked per subscription by
        :meth:`admit`, and each receiver counts its own rejections)."""
        verified = self.signer.verified
        seen = (key, sent_tick, data)
        right = verified.get(seen)
        if right is None:
            expected = _mac(self._secret, b"".join((self.signer.prefix(key), data[:HEADER_BYTES],
                                                    _tick_bytes(sent_tick),
                                                    data[ENVELOPE_BYTES:])))
            right = hmac.compare_digest(expected, data[HEADER_BYTES:ENVELOPE_BYTES])
            if len(verified) >= VERIFIED_MEMORY:
                verified.clear()
            verified[seen] = right
        if right:
            return True
        self._count("unauthenticated")
        return False

    def screen(self, key: str, data: bytes, sent_tick: int | None) -> bool:
        """Checks 1-2 (size, version and tag): :meth:`prescreen`, then :meth:`screen_tag`."""
        return self.prescreen(data) and self.screen_tag(key, data, sent_tick)

    def _count(self, reason: str) -> None:
        with self._lock:
            self.rejected[reason] += 1
        for watcher in self._rejection_watchers:
            watcher(reason)

    def admit(self, key: str, data: bytes, sent_tick: int | None,
              seen: dict[str, _KeyState]) -> bytes | None:
        """Checks 3-5 (sender, freshness, rate) of a screened envelope received on ``key``:
        its payload, or None (counted); ``seen``: the receiving subscription's memory of
        each key. On the loop thread."""
        _, sender, epoch, counter = _HEAD.unpack_from(data)
        reason = None
        state = seen.get(key)
        if state is None:
            state = seen[key] = _KeyState()
        if sender != (sender_of(key) or 0):
            reason = "sender-mismatch"
        elif epoch < state.epoch or (epoch == state.epoch and counter <= state.counter):
            reason = "replay"
        elif epoch > state.epoch and (epoch > time.time_ns() + MAX_EPOCH_AHEAD_NS
                                      or counter > MAX_COUNTER_STEP):
            reason = "implausible"
        elif epoch == state.epoch and counter - state.counter > MAX_COUNTER_STEP:
            reason = "implausible"
        elif not self._within_rate(state, sent_tick):
            reason = "rate"
        if reason is not None:
            self._count(reason)
            return None
        state.epoch, state.counter = epoch, counter
        self.accepted += 1
        return data[ENVELOPE_BYTES:]

    def check(self, key: str, data: bytes, sent_tick: int | None,
              seen: dict[str, _KeyState]) -> bytes | None:
        """Every check of the module docstring, in order: the payload, or None (counted)."""
        if not self.screen(key, data, sent_tick):
            return None
        return self.admit(key, data, sent_tick, seen)

    def _within_rate(self, state: _KeyState, sent_tick: int | None) -> bool:
        if sent_tick is not None:
            if state.tick is None or sent_tick > state.tick:
                state.tick, state.in_tick = sent_tick, 0
            # an older tick counts against the newest one's budget
            if state.in_tick >= self.max_per_tick:
                return False
            state.in_tick += 1
            return True
        second = time.monotonic_ns() // 10**9
        if second != state.second:
            state.second, state.in_second = second, 0
        if state.in_second >= self.max_untimed_per_s:
            return False
        state.in_second += 1
        return True

    # -- the Transport interface ----------------------------------------------------------

    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        """Seal ``payload`` (module docstring) and publish it on the inner transport."""
        self._check_open(f"publish on {key!r}")
        await self._inner.publish(key, self.signer.seal(key, payload, sent_tick),
                                  sent_tick=sent_tick)

    async def subscribe(self, key_expr: str, callback: DeliveryCallback) -> Subscription:
        """Subscribe on the inner transport; only deliveries passing :meth:`check` reach
        ``callback`` (with the bare payload). Over a transport with receive threads of its
        own (``screens_off_loop``: Zenoh) checks 1-2 run there and checks 3-5 on the loop;
        otherwise :meth:`check` runs whole on the loop."""
        self._check_open(f"subscribe to {key_expr!r}")
        sub = _AuthSubscription(self._subs)

        def deliver(delivery: Delivery, payload: bytes) -> None:
            checked = Delivery(delivery.key, payload, delivery.sent_tick)
            callback(checked)
            self._delivered(checked)

        def on_screened(delivery: Delivery) -> None:  # checks 1-2 passed on a receive thread
            if sub.closed:
                return
            payload = self.admit(delivery.key, delivery.payload, delivery.sent_tick, sub.keys)
            if payload is not None:
                deliver(delivery, payload)

        def on_delivery(delivery: Delivery) -> None:  # every check here, on the loop
            if sub.closed:
                return
            payload = self.check(delivery.key, delivery.payload, delivery.sent_tick, sub.keys)
            if payload is not None:
                deliver(delivery, payload)

        if self._inner.screens_off_loop:
            sub.inner = await self._inner.subscribe_screened(key_expr, on_screened,
                                                             self.screen_tag, self.prescreen)
        else:
            sub.inner = await self._inner.subscribe(key_expr, on_delivery)
        self._subs[id(sub)] = sub
        return sub

    async def declare_liveliness(self, key: str) -> Subscription:
        """Pass-through (a token carries no payload to authenticate)."""
        self._check_open(f"declare liveliness token {key!r}")
        return await self._inner.declare_liveliness(key)

    async def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback
    ) -> Subscription:
        """Pass-through."""
        self._check_open(f"subscribe to liveliness {key_expr!r}")
        return await self._inner.subscribe_liveliness(key_expr, callback)

    def rejected_counts(self) -> dict[str, int]:
        """Messages this layer dropped, by reason (cumulative)."""
        with self._lock:
            return dict(self.rejected)

    def watch_rejections(self, callback: Callable[[str], None]) -> None:
        """``callback(reason)`` at every drop (on the thread that checked the message)."""
        self._rejection_watchers = (*self._rejection_watchers, callback)

    def link_counters(self) -> dict[int, LinkCounters]:
        return self._inner.link_counters()

    def lost_sent_before(self, tick: int) -> int:
        return self._inner.lost_sent_before(tick)

    def sender_side_sent_before(self, tick: int) -> dict[str, int]:
        return self._inner.sender_side_sent_before(tick)

    def advance_to(self, tick: int) -> None:
        self._inner.advance_to(tick)

    def set_link_loss(self, tick: int, loss: Mapping[int, float]) -> None:
        self._inner.set_link_loss(tick, loss)

    async def close(self) -> None:
        """Close own subscriptions; close the inner transport unless ``close_inner=False``."""
        if self._closed:
            return
        self._closed = True
        for sub in list(self._subs.values()):
            sub.close()
        self._subs.clear()
        if self._close_inner:
            await self._inner.close()
