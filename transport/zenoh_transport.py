"""Zenoh transport: one peer session per process, explicit loopback endpoints, no multicast.

Configuration applied by :meth:`ZenohTransport.open` (nothing is discovered implicitly),
on top of a Zenoh JSON5 configuration when one is given (``--zenoh-config FILE``:
:func:`read_zenoh_config`; its TLS, authentication and access-control sections are kept,
the settings below replace its own):

* ``mode`` (default ``peer``), ``listen/endpoints`` and ``connect/endpoints`` exactly as given
  (an empty ``listen`` means *no* listener -- Zenoh's default peer listener ``tcp/[::]:0`` on
  every interface is replaced);
* ``scouting/multicast/enabled = false``;
* ``scouting/gossip/enabled = gossip`` (default **false**). Zenoh peers in the default
  ``peer_to_peer`` routing mode do *not* forward for each other: with gossip off, two peers
  talk only if one connects to the other, so build a full mesh (:func:`mesh_endpoints`).
  With gossip on, peers learn each other's *listen* locators from peers they are connected to
  and auto-connect (a star around the world then becomes a mesh, provided every peer listens);
  gossip never leaves the connected component, so separate runs on separate ports stay apart;
* ``connect/retry`` = every ``connect_retry_ms`` (default 100 ms, no backoff) so a peer started
  before its listener connects within ~0.1 s of the listener appearing;
* ``scouting/delay = 100`` ms: the longest ``open()`` blocks waiting for configured connects
  (Zenoh's default 500 ms);
* ``open/return_conditions/declares = false``: zenoh 1.10.2 races on this start condition and
  about one ``open()`` in four blocked for the whole scouting delay although the link was up
  after ~2 ms (a put issued right after ``open()`` was still heard 200/200 times without it);
* ``transport/shared_memory/enabled = false`` (plain TCP on loopback; no /dev/shm use).

Subscriptions: one Zenoh subscriber per key expression per transport, shared by every
subscription to it (the agents of a process share the process's session, and each
subscribes to every other UAV's prediction key), its callback run on a thread of that
subscriber's own (zenoh-python's ``indirect`` callback, fed by a channel from Zenoh's
receive thread): the sample is copied once, each subscription's checks run there, and the
subscriptions that keep it get it in one post to the loop (:class:`_SharedSubscriber`).
A process has a thread per key expression, not per subscription (:func:`_subscriber_thread`
says why not none).

Wire format: the payload bytes as given; ``sent_tick`` as the sample attachment, 8 bytes
little-endian signed (no attachment when None).

Congestion control: puts use ``CongestionControl.BLOCK`` by default. With Zenoh's default
``DROP`` a put is silently discarded when the TX queue is full for more than ~1 ms; on this
2-CPU container with 4 busy-looping processes, bursts of 50 x 20 kB or 500 x 2 kB lost up to
60 % of the messages in 3 trials out of 20 (none were lost unloaded). ``BLOCK`` lost nothing;
``publish`` then waits on the loop thread until the local TX queue drains (worst single
put 18 ms under that load, sub-millisecond otherwise). ``congestion_control="drop"`` restores
Zenoh's behaviour.

Measured connect latency (zenoh 1.10.2, Python 3.11, loopback, 30 fresh pairs, probing with a
put every 1 ms until the first receipt):

* listener opened first, then the connector: opening both takes ~2 ms (max ~7 ms); after a
  subscriber is declared the first put is heard after **~1.5 ms (max ~9 ms)**: the
  declaration has to reach the publisher's side, so a put issued right after ``subscribe()``
  is usually *lost* (heard 3/30). Fresh pair to first receipt: ~4 ms median, ~12 ms max.
* connector opened first (nothing listening yet): its ``open()`` returns after the 100 ms
  scouting delay and keeps retrying in the background; once the listener is up the first
  put is heard after ~3 ms median, ~110 ms max (one retry period).

Never rely on a fixed sleep. Either probe (publish until the first receipt, bounded timeout),
or use liveliness as the readiness signal: declare your subscriptions first and your token
last; a peer that sees the token over a direct link has already received the subscription
declarations (declarations travel in order on one link), so its next put is heard.

Threading: Zenoh invokes callbacks on threads of its own. The callbacks here only copy bytes out
(``sample.payload.to_bytes()``), run the subscription's checks if it has them
(:meth:`ZenohTransport.subscribe_screened`: the authenticating layer's size and version
byte on the bare payload first, then its tag, so a flood of forgeries never reaches the
loop and a flood of junk costs one copy and one comparison), parse the attachment and hand
a :class:`Delivery` to the subscribing loop with ``loop.call_soon_threadsafe``; they never
block or call Zenoh. Each such callback holds the interpreter lock while it runs, which the
event loop then waits for: under a flood the work per message is what starves the loop
(docs/security.md, "In realtime").
"""

from __future__ import annotations

import asyncio
import functools
import json
import logging
import socket
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import zenoh

from transport.base import Delivery, DeliveryCallback, LivelinessCallback, Prescreen, Screen
from transport.base import Subscription
from transport.base import Transport
from transport.base import validate_sent_tick
from transport.keys import validate_key, validate_key_expr

__all__ = [
    "ZenohTransport",
    "free_tcp_port",
    "loopback_endpoint",
    "mesh_endpoints",
    "read_zenoh_config",
    "link_protocol",
    "encode_tick",
    "decode_tick",
]

_log = logging.getLogger(__name__)

Mode = Literal["peer", "client", "router"]
Congestion = Literal["block", "drop"]


# --------------------------------------------------------------------------- helpers


def free_tcp_port() -> int:
    """A TCP port that was free on 127.0.0.1 a moment ago (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def port_bindable(port: int, host: str = "127.0.0.1") -> bool:
    """True if a listener could bind ``host:port`` now, with ``SO_REUSEADDR`` as Zenoh's
    listeners use it (TIME_WAIT leftovers of a finished run do not count as busy)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


class PortsInUseError(RuntimeError):
    """A fixed port range asked for cannot be bound on 127.0.0.1."""


def consecutive_ports(base: int | None, count: int) -> list[int]:
    """``count`` TCP ports on 127.0.0.1: free ones picked by the OS when ``base`` is None,
    else ``base, base+1, ...`` after checking each can be bound now.

    The check is no stricter than Zenoh's own listener bind: like it, it sets
    ``SO_REUSEADDR``, so a port whose last run's connections sit in TIME_WAIT is usable at
    once, while a port some program listens on (or holds bound) is still reported busy."""
    if base is None:
        return [free_tcp_port() for _ in range(count)]
    ports = list(range(base, base + count))
    busy = [port for port in ports if not port_bindable(port)]
    if busy:
        raise PortsInUseError(
            f"ports {busy} on 127.0.0.1 are in use (this run needs {count} consecutive ports "
            f"from {base})"
        )
    return ports


Protocol = Literal["tcp", "tls"]


def loopback_endpoint(port: int, protocol: Protocol = "tcp") -> str:
    """``tcp/127.0.0.1:<port>`` (or ``tls/...``)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
        raise ValueError(f"port must be an int in 1..65535, got {port!r}")
    if protocol not in ("tcp", "tls"):
        raise ValueError(f"protocol must be 'tcp' or 'tls', got {protocol!r}")
    return f"{protocol}/127.0.0.1:{port}"


def mesh_endpoints(ports: Sequence[int], index: int,
                   protocol: Protocol = "tcp") -> tuple[list[str], list[str]]:
    """``(listen, connect)`` for member ``index`` of a full mesh on loopback.

    Member ``i`` listens on ``ports[i]`` and connects to every ``ports[j]`` with ``j < i``, so
    every pair has exactly one link whatever the start order (connects retry in background).
    """
    if not 0 <= index < len(ports):
        raise ValueError(f"index {index} out of range for {len(ports)} ports")
    return ([loopback_endpoint(ports[index], protocol)],
            [loopback_endpoint(p, protocol) for p in ports[:index]])


def read_zenoh_config(path: Path) -> str:
    """The text of the Zenoh JSON5 configuration file ``path``, checked by Zenoh itself
    (its schema: an unknown or mistyped field is an error). ValueError naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"--zenoh-config {path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ValueError(f"--zenoh-config {path}: not UTF-8 text") from None
    try:
        zenoh.Config.from_json5(text)
    except zenoh.ZError as exc:
        raise ValueError(f"--zenoh-config {path}: {exc}") from None
    return text


def link_protocol(config: str | None) -> Protocol:
    """The protocol of the loopback endpoints ``run`` and ``launch`` choose: ``tls`` when
    the Zenoh configuration gives a TLS listen certificate
    (``transport.link.tls.listen_certificate``), else ``tcp``."""
    if not config:
        return "tcp"
    cert = zenoh.Config.from_json5(config).get_json("transport/link/tls/listen_certificate")
    return "tls" if json.loads(cert) is not None else "tcp"


def encode_tick(tick: int) -> bytes:
    """8-byte little-endian signed encoding of a tick (the sample attachment)."""
    return int(tick).to_bytes(8, "little", signed=True)


def decode_tick(data: bytes | None) -> int | None:
    """Inverse of :func:`encode_tick`; None if absent or not exactly 8 bytes."""
    if data is None or len(data) != 8:
        return None
    return int.from_bytes(data, "little", signed=True)


def _check_endpoints(name: str, endpoints: Sequence[str]) -> list[str]:
    if isinstance(endpoints, str):
        raise ValueError(f"{name} must be a sequence of endpoint strings, not a single string")
    out: list[str] = []
    for ep in endpoints:
        if not isinstance(ep, str) or "/" not in ep or ep.startswith("/"):
            raise ValueError(f"{name}: invalid endpoint {ep!r} (expected e.g. 'tcp/127.0.0.1:7447')")
        out.append(ep)
    return out


def build_config(
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    mode: Mode = "peer",
    gossip: bool = False,
    connect_retry_ms: int = 100,
    extra: Mapping[str, Any] | None = None,
    base: str | None = None,
) -> zenoh.Config:
    """The :class:`zenoh.Config` used by :meth:`ZenohTransport.open` (see module docstring).

    ``base``: a Zenoh JSON5 configuration to start from (:func:`read_zenoh_config`); the
    settings of the module docstring replace its own. ``extra`` maps config paths
    (``"transport/unicast/lowlatency"``) to JSON-serialisable values, inserted last
    (escape hatch).
    """
    if mode not in ("peer", "client", "router"):
        raise ValueError(f"mode must be 'peer', 'client' or 'router', got {mode!r}")
    if isinstance(connect_retry_ms, bool) or not isinstance(connect_retry_ms, int) or connect_retry_ms <= 0:
        raise ValueError(f"connect_retry_ms must be a positive int, got {connect_retry_ms!r}")
    cfg = zenoh.Config.from_json5(base) if base else zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints", json.dumps(_check_endpoints("listen", listen)))
    cfg.insert_json5("connect/endpoints", json.dumps(_check_endpoints("connect", connect)))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    cfg.insert_json5(
        "connect/retry",
        json.dumps(
            {
                "period_init_ms": connect_retry_ms,
                "period_max_ms": connect_retry_ms,
                "period_increase_factor": 1,
            }
        ),
    )
    cfg.insert_json5("transport/shared_memory/enabled", "false")
    # Zenoh 1.10 races on this start condition: ~1 open in 4 missed the event and blocked for
    # the whole scouting/delay (500 ms) although the link was up after ~2 ms.
    cfg.insert_json5("open/return_conditions/declares", "false")
    # How long open() waits for configured connects to succeed before returning anyway (ms).
    cfg.insert_json5("scouting/delay", "100")
    for path, value in (extra or {}).items():
        cfg.insert_json5(path, json.dumps(value))
    return cfg


# --------------------------------------------------------------------------- handles


class _ZenohHandle:
    """A subscription or token: ``close()`` undeclares it once (idempotent)."""

    __slots__ = ("closed", "_entity", "_on_close")

    def __init__(self, on_close: Callable[[_ZenohHandle], None]) -> None:
        self.closed = False
        self._entity: Any = None  # zenoh.Subscriber | zenoh.LivelinessToken
        self._on_close = on_close

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        entity, self._entity = self._entity, None
        _undeclare(entity)
        self._on_close(self)


def _undeclare(entity: Any) -> None:
    """Undeclare a Zenoh subscriber or token (None: nothing to do)."""
    if entity is not None:
        try:
            entity.undeclare()
        except zenoh.ZError:  # already undeclared / session closed
            pass


def _subscriber_thread(callback: Callable[[zenoh.Sample], None]) -> zenoh.handlers.Callback:
    """``callback`` as a handler run on a Python thread of the subscriber's own, fed through
    a channel by Zenoh's receive thread (``indirect=True``, zenoh-python's default).

    Not on Zenoh's receive thread (``indirect=False``, no thread at all): a callback there
    waits for the interpreter lock on the thread that reads the link, so a flood on one key
    holds up every other key's samples behind it, and realtime runs missed deadlines under
    floods that cost them none here (docs/security.md, "A regression, found and fixed").
    A subscriber is shared by every subscription to its key expression, so a process has a
    thread per key expression: about 1,000 in a 1,000-UAV ``launch``, where a subscriber
    per subscription asked for half a million ("can't start new thread")."""
    return zenoh.handlers.Callback(callback, indirect=True)


def _post(loop: asyncio.AbstractEventLoop, fn: Callable[..., None], *args: Any) -> None:
    """Hand ``fn(*args)`` to ``loop`` from a foreign thread; drop it if the loop is closed."""
    try:
        loop.call_soon_threadsafe(fn, *args)
    except RuntimeError:
        pass


class _Member:
    """One subscription of a shared subscriber: its handle, callback and checks."""

    __slots__ = ("handle", "callback", "screen", "prescreen")

    def __init__(self, handle: _ZenohHandle, callback: DeliveryCallback,
                 screen: Screen | None, prescreen: Prescreen | None) -> None:
        self.handle = handle
        self.callback = callback
        self.screen = screen
        self.prescreen = prescreen


class _SharedSubscriber:
    """The one Zenoh subscriber of a transport for one key expression (and loop), shared by
    every subscription to it: the agents of a process each subscribe to every other UAV's
    prediction key, and one Zenoh subscriber each made N - 1 of them per agent (with 500
    agents in a process, 500 copies of every sample taken through the binding and 500
    posts to the loop). Each sample is now copied and its key and tick read once, each
    member's ``prescreen`` and ``screen`` run (in subscription order, the cheap checks first,
    as for one subscriber), and the members that keep it get it in one post to the loop,
    in subscription order."""

    __slots__ = ("transport", "key_expr", "loop", "entity", "members")

    def __init__(self, transport: ZenohTransport, key_expr: str,
                 loop: asyncio.AbstractEventLoop) -> None:
        self.transport = transport
        self.key_expr = key_expr
        self.loop = loop
        self.entity: Any = None  # zenoh.Subscriber
        # replaced whole on the loop, read whole on the subscriber's thread: no lock needed
        self.members: tuple[_Member, ...] = ()

    def add(self, member: _Member) -> None:
        self.members = (*self.members, member)

    def remove(self, member: _Member) -> bool:
        """Take ``member`` out; True when none is left."""
        self.members = tuple(m for m in self.members if m is not member)
        return not self.members

    def on_sample(self, sample: zenoh.Sample) -> None:
        """On the subscriber's thread: copy, check, post once (never raises into Zenoh)."""
        members = self.members
        try:
            payload = sample.payload.to_bytes()
        except Exception:
            _log.exception("dropping undecodable sample")
            return
        keep = [m for m in members if m.prescreen is None or _checked(m.prescreen, payload)]
        if not keep:
            return
        try:
            if sample.kind != zenoh.SampleKind.PUT:
                return
            key = str(sample.key_expr)
            att = sample.attachment
            sent_tick = None if att is None else decode_tick(att.to_bytes())
        except Exception:
            _log.exception("dropping undecodable sample")
            return
        keep = [m for m in keep if m.screen is None or _checked(m.screen, key, payload, sent_tick)]
        if keep:
            _post(self.loop, self.deliver, keep, Delivery(key, payload, sent_tick))

    def deliver(self, members: list[_Member], delivery: Delivery) -> None:
        """On the loop: each member still open gets ``delivery``, in order; one whose callback
        raises is reported to the loop's exception handler (as a callback posted on its own
        would be) and the rest still get it."""
        delivered = self.transport._delivered
        for m in members:
            if m.handle.closed:
                continue
            try:
                m.callback(delivery)
                delivered(delivery)
            except (SystemExit, KeyboardInterrupt):
                raise
            except BaseException as exc:
                self.loop.call_exception_handler({
                    "message": f"Exception in a delivery callback on {delivery.key!r}",
                    "exception": exc,
                })


def _checked(check: Callable[..., bool], *args: Any) -> bool:
    """A member's check on the subscriber's thread; one that raises refuses the sample
    (logged)."""
    try:
        return bool(check(*args))
    except Exception:
        _log.exception("dropping undecodable sample")
        return False


# --------------------------------------------------------------------------- transport


class ZenohTransport(Transport):
    """A :class:`Transport` over one Zenoh session. Create with :meth:`open`."""

    screens_off_loop = True

    def __init__(self, session: zenoh.Session, *, congestion_control: Congestion = "block") -> None:
        """Wrap an already opened session (prefer :meth:`open`). The transport owns it."""
        if congestion_control not in ("block", "drop"):
            raise ValueError(
                f"congestion_control must be 'block' or 'drop', got {congestion_control!r}"
            )
        self._session = session
        self._congestion = (
            zenoh.CongestionControl.BLOCK
            if congestion_control == "block"
            else zenoh.CongestionControl.DROP
        )
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._handles: dict[int, _ZenohHandle] = {}
        self._shared: dict[tuple[str, asyncio.AbstractEventLoop], _SharedSubscriber] = {}
        self._close_task: asyncio.Future[None] | None = None

    @classmethod
    async def open(
        cls,
        listen: Sequence[str] = (),
        connect: Sequence[str] = (),
        mode: Mode = "peer",
        *,
        gossip: bool = False,
        connect_retry_ms: int = 100,
        congestion_control: Congestion = "block",
        extra_config: Mapping[str, Any] | None = None,
        base_config: str | None = None,
    ) -> ZenohTransport:
        """Open a session with explicit endpoints (see module docstring), starting from the
        Zenoh JSON5 configuration ``base_config`` when given; runs in a thread.

        Raises ``zenoh.ZError`` if Zenoh refuses (e.g. a listen port already in use).
        """
        cfg = build_config(
            listen=listen,
            connect=connect,
            mode=mode,
            gossip=gossip,
            connect_retry_ms=connect_retry_ms,
            extra=extra_config,
            base=base_config,
        )
        if congestion_control not in ("block", "drop"):
            raise ValueError(
                f"congestion_control must be 'block' or 'drop', got {congestion_control!r}"
            )
        session = await asyncio.to_thread(zenoh.open, cfg)
        return cls(session, congestion_control=congestion_control)

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session (for diagnostics: ``session.info.peers_zid()``)."""
        return self._session

    def peer_count(self) -> int:
        """Number of peers this session currently has a link with."""
        if self._closed:
            return 0
        return len(self._session.info.peers_zid())

    def _new_handle(self) -> _ZenohHandle:
        def forget(h: _ZenohHandle) -> None:
            self._handles.pop(id(h), None)

        handle = _ZenohHandle(forget)
        self._handles[id(handle)] = handle
        return handle

    # -- data -------------------------------------------------------------------------

    async def publish(self, key: str, payload: bytes, *, sent_tick: int | None = None) -> None:
        """Put ``payload`` on ``key`` via a cached publisher; ``sent_tick`` as attachment."""
        self._check_open(f"publish on {key!r}")
        pub = self._publishers.get(key)
        if pub is None:
            validate_key(key)
            pub = self._session.declare_publisher(key, congestion_control=self._congestion)
            self._publishers[key] = pub
        tick = validate_sent_tick(sent_tick)
        data = payload if type(payload) is bytes else bytes(payload)
        pub.put(data, attachment=None if tick is None else encode_tick(tick))

    async def subscribe(self, key_expr: str, callback: DeliveryCallback) -> Subscription:
        """Declare a Zenoh subscriber; deliveries are posted to the calling loop."""
        return await self.subscribe_screened(key_expr, callback, None)

    async def subscribe_screened(self, key_expr: str, callback: DeliveryCallback,
                                 screen: Screen | None,
                                 prescreen: Prescreen | None = None) -> Subscription:
        """:meth:`subscribe` with ``prescreen`` and ``screen`` run on the subscriber's thread,
        before anything is posted to the loop: a delivery they refuse never reaches the loop.

        Cheapest first (a flood pays only for what it gets through): the payload is copied
        out and ``prescreen(payload)`` runs before anything else of the sample is read (its
        kind, key, attachment: each a Python object made by Zenoh's binding), then
        ``screen(key, payload, sent_tick)``, and only then a :class:`Delivery` is made and
        posted. A sample that is not a PUT (a DELETE: no payload) is dropped after the
        prescreen."""
        self._check_open(f"subscribe to {key_expr!r}")
        validate_key_expr(key_expr)
        loop = asyncio.get_running_loop()
        handle = self._new_handle()
        member = _Member(handle, callback, screen, prescreen)
        shared = self._shared.get((key_expr, loop))
        if shared is None:
            shared = _SharedSubscriber(self, key_expr, loop)
            shared.add(member)  # before the declaration: a sample right after it is kept
            try:
                shared.entity = self._session.declare_subscriber(
                    key_expr, _subscriber_thread(shared.on_sample))
            except BaseException:
                handle.close()
                raise
            self._shared[key_expr, loop] = shared
        else:
            shared.add(member)
        handle._on_close = functools.partial(self._forget_member, shared, member)
        return handle

    def _forget_member(self, shared: _SharedSubscriber, member: _Member,
                       handle: _ZenohHandle) -> None:
        """A subscription closed: out of its shared subscriber, which is undeclared with
        its last member."""
        self._handles.pop(id(handle), None)
        if shared.remove(member):
            self._shared.pop((shared.key_expr, shared.loop), None)
            entity, shared.entity = shared.entity, None
            _undeclare(entity)

    # -- liveliness -------------------------------------------------------------------

    async def declare_liveliness(self, key: str) -> Subscription:
        """Declare a liveliness token on ``key``; ``close()`` withdraws it."""
        self._check_open(f"declare liveliness token {key!r}")
        validate_key(key)
        handle = self._new_handle()
        try:
            handle._entity = self._session.liveliness().declare_token(key)
        except BaseException:
            handle.close()
            raise
        return handle

    async def subscribe_liveliness(
        self, key_expr: str, callback: LivelinessCallback
    ) -> Subscription:
        """Liveliness subscriber with ``history=True`` (existing tokens reported as alive)."""
        self._check_open(f"subscribe to liveliness {key_expr!r}")
        validate_key_expr(key_expr)
        loop = asyncio.get_running_loop()
        handle = self._new_handle()

        def deliver(key: str, alive: bool) -> None:  # on the loop
            if not handle.closed:
                callback(key, alive)

        def on_sample(sample: zenoh.Sample) -> None:  # on the subscriber's thread
            try:
                key = str(sample.key_expr)
                alive = sample.kind == zenoh.SampleKind.PUT
            except Exception:
                _log.exception("dropping undecodable liveliness sample")
                return
            _post(loop, deliver, key, alive)

        try:
            handle._entity = self._session.liveliness().declare_subscriber(
                key_expr, _subscriber_thread(on_sample), history=True
            )
        except BaseException:
            handle.close()
            raise
        return handle

    # -- lifecycle --------------------------------------------------------------------

    async def close(self) -> None:
        """Undeclare publishers, subscribers and tokens, then close the session. Idempotent;
        concurrent callers all wait for the same close."""
        if self._close_task is None:
            self._closed = True
            self._close_task = asyncio.ensure_future(self._do_close())
        await asyncio.shield(self._close_task)

    async def _do_close(self) -> None:
        for handle in list(self._handles.values()):
            handle.close()
        self._handles.clear()
        for pub in self._publishers.values():
            try:
                pub.undeclare()
            except zenoh.ZError:
                pass
        self._publishers.clear()
        await asyncio.to_thread(self._session.close)
