"""A thin MAVLink 2 link over our own sockets, with fault counters, signing and a .tlog.

pymavlink is wrapped, not used through ``mavutil``: a ``pymavlink.dialects.v20.common.MAVLink``
object encodes and parses (``robust_parsing`` on, so bad bytes come back as ``BAD_DATA``
instead of raising), and this module owns the socket: ``sendall`` (a short write never
silently drops half a frame), explicit end-of-file detection, and one parser per peer, so a
restarted peer starts from a clean parser and signing state.

Fault kinds counted by :class:`LinkStats` (see ``hil/README.md``):

* ``bad_crc`` -- a frame whose checksum does not match (corrupted or truncated frames: a
  truncated frame swallows the start of the next one and fails its CRC);
* ``bad_bytes`` -- bytes that are not the start of a frame (garbage; one count per run of
  garbage, ``bad_bytes_total`` counts the bytes);
* ``bad_signature`` -- signing on: a signed frame with a wrong signature or a replayed
  timestamp; ``unsigned_rejected`` -- signing on: an unsigned frame (refused);
* ``bad_data_other`` -- any other parse error;
* ``unknown_messages`` -- a valid frame whose message id is not in the common dialect.

.tlog: each packet as an 8-byte big-endian Unix time in microseconds, its two low bits
cleared (pymavlink's reader takes them as a link number), then the raw packet including any
signature -- the format ``mavutil.mavlink_connection(path)`` and ``mavlogdump.py`` read.
"""

from __future__ import annotations

import hashlib
import select
import socket
import struct
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Iterable

from pymavlink.dialects.v20 import common as mavlink2

from odrc.errors import ConfigError

#: Signing link ids of our two sides (any 0..255; distinct so that tlogs tell them apart).
LINK_ID_BRIDGE = 1
LINK_ID_AUTOPILOT = 2
#: Messages the autopilot side may send unsigned to a signing bridge: none (all refused).
RECV_CHUNK = 65536


class LinkClosed(ConnectionError):
    """The peer closed the connection (end of file) or the socket failed."""


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 secret key from a file.

    The file holds either 64 hexadecimal digits (the key itself) or any other text, a
    passphrase, whose SHA-256 is the key (MAVProxy's ``signing setup PASSPHRASE``
    convention).  Surrounding white space is ignored.

    Raises
    ------
    ConfigError
        Unreadable or empty file.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"--signing-key = {str(path)!r}: cannot read the file ({exc.strerror})") from None
    text = raw.strip()
    if not text:
        raise ConfigError(f"--signing-key = {str(path)!r}: the file is empty; expected 64 hex digits or a passphrase")
    try:
        s = text.decode("ascii")
        if len(s) == 64:
            return bytes.fromhex(s)
    except (UnicodeDecodeError, ValueError):
        pass
    return hashlib.sha256(text).digest()


@dataclass
class LinkStats:
    """Counters of one side of a link, over every peer it has had."""

    messages_received: int = 0
    messages_sent: int = 0
    bytes_received: int = 0
    bytes_sent: int = 0
    bad_crc: int = 0
    bad_bytes: int = 0
    bad_bytes_total: int = 0
    bad_signature: int = 0
    unsigned_rejected: int = 0
    bad_data_other: int = 0
    unknown_messages: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)

    @property
    def parse_faults(self) -> int:
        return self.bad_crc + self.bad_bytes + self.bad_data_other


class TlogWriter:
    """Writes packets to a .tlog (module docstring); flushed at least every ``flush_s`` seconds."""

    def __init__(self, path: str | Path, flush_s: float = 0.5) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._flush_s = float(flush_s)
        self._last_flush = time.monotonic()
        self.packets = 0
        self._last_us = 0

    def write(self, packet: bytes) -> None:
        us = int(time.time() * 1e6) & ~3
        if us <= self._last_us:                   # keep the timestamps non-decreasing
            us = self._last_us
        self._last_us = us
        self._fh.write(struct.pack(">Q", us) + packet)
        self.packets += 1
        now = time.monotonic()
        if now - self._last_flush >= self._flush_s:
            self._fh.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.flush()
            self._fh.close()


def new_mavlink(src_system: int, src_component: int, *, signing_key: bytes | None = None,
                link_id: int = 0, stats: LinkStats | None = None) -> mavlink2.MAVLink:
    """A MAVLink 2 encoder/parser with robust parsing and, with a key, signing both ways.

    With a key every outgoing frame is signed and every incoming unsigned frame is refused
    (``stats.unsigned_rejected`` counts them); signed frames with a bad signature or a
    replayed timestamp are refused too (``bad_signature``).
    """
    mav = mavlink2.MAVLink(None, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    if signing_key is not None:
        if len(signing_key) != 32:
            raise ConfigError(f"signing key: expected 32 bytes, got {len(signing_key)}")
        mav.signing.secret_key = signing_key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = int(link_id) & 0xFF
        # 10 us units since 2015-01-01 (MAVLink 2 signing spec); +1 per signed frame.
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)

        def refuse(_mav, _msg_id) -> bool:
            return False

        mav.signing.allow_unsigned_callback = refuse
    return mav


class MavParser:
    """Parses incoming bytes with a MAVLink object, counts faults into ``stats``, logs to a tlog."""

    def __init__(self, mav: mavlink2.MAVLink, stats: LinkStats, tlog: TlogWriter | None = None) -> None:
        self.mav, self.stats, self.tlog = mav, stats, tlog
        self._badsig_seen = 0
        self._reject_seen = 0

    def feed(self, data: bytes) -> list:
        """Parse bytes (also used by UDP links); see :meth:`receive`."""
        st = self.stats
        st.bytes_received += len(data)
        msgs = self.mav.parse_buffer(data) or []
        out = []
        for m in msgs:
            t = m.get_type()
            if t == "BAD_DATA":
                self._count_bad(m)
                continue
            if t.startswith("UNKNOWN_"):
                st.unknown_messages += 1
            st.messages_received += 1
            out.append(m)
            if self.tlog is not None:
                self.tlog.write(bytes(m.get_msgbuf()))
        return out

    def _count_bad(self, m) -> None:
        st = self.stats
        reason = str(getattr(m, "reason", ""))
        if "Invalid signature" in reason:
            sg = self.mav.signing
            bad = sg.badsig_count - self._badsig_seen
            rej = sg.reject_count - self._reject_seen
            self._badsig_seen, self._reject_seen = sg.badsig_count, sg.reject_count
            if bad > 0:
                st.bad_signature += 1
            elif rej > 0:
                st.unsigned_rejected += 1
            else:                                  # signed, good key, replayed timestamp
                st.bad_signature += 1
        elif "CRC" in reason:
            st.bad_crc += 1
        elif "prefix" in reason:
            st.bad_bytes += 1
            st.bad_bytes_total += len(getattr(m, "data", b"") or b"")
        else:
            st.bad_data_other += 1


class MavlinkLink:
    """One connected MAVLink stream: a socket, a parser/encoder, counters and an optional tlog.

    Parameters
    ----------
    sock : socket.socket
        A connected TCP socket (``TCP_NODELAY`` is set here).
    mav : MAVLink
        From :func:`new_mavlink`.
    stats : LinkStats
        Shared counters (they outlive the link).
    tlog : TlogWriter or None
    send_timeout_s : float
        Bound of one send (a peer that stops reading cannot block us for longer).
    spin_s : float
        Before blocking in ``select``, poll the socket without blocking for up to this long.
        On a virtual machine a blocked process's CPU may halt, and waking it costs the
        sender tens of microseconds per packet; a short spin keeps a lockstep ping-pong
        out of that (measured in ``bench/hil_speed.py``).  0 = never spin.
    """

    def __init__(self, sock: socket.socket, mav: mavlink2.MAVLink, stats: LinkStats,
                 tlog: TlogWriter | None = None, send_timeout_s: float = 2.0, spin_s: float = 0.0) -> None:
        self.sock = sock
        self.mav = mav
        self.stats = stats
        self.tlog = tlog
        self.closed = False
        self.received_any = False
        self._send_timeout = float(send_timeout_s)
        self.spin_s = float(spin_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        self.parser = MavParser(mav, stats, tlog)
        try:
            self.peer = "%s:%d" % sock.getpeername()[:2]
        except OSError:
            self.peer = "?"

    # -- sending -------------------------------------------------------------------------
    def send(self, msgs: Iterable) -> None:
        """Pack and send messages in one ``sendall``; raises :class:`LinkClosed` on failure."""
        packets = [m.pack(self.mav) for m in msgs]
        self.send_packets(packets)

    def send_packets(self, packets: list[bytes]) -> None:
        if self.closed:
            raise LinkClosed("link already closed")
        data = b"".join(packets)
        try:
            self._sendall(data)
        except OSError as exc:
            self.close()
            raise LinkClosed(f"send failed: {exc}") from None
        self.stats.messages_sent += len(packets)
        self.stats.bytes_sent += len(data)
        if self.tlog is not None:
            for p in packets:
                self.tlog.write(p)

    def _sendall(self, data: bytes) -> None:
        """``sendall`` on the non-blocking socket, bounded by ``send_timeout_s``."""
        view = memoryview(data)
        deadline = None
        while view:
            try:
                n = self.sock.send(view)
                view = view[n:]
            except (BlockingIOError, InterruptedError):
                now = time.monotonic()
                if deadline is None:
                    deadline = now + self._send_timeout
                if now >= deadline:
                    raise TimeoutError(f"peer did not read for {self._send_timeout:g} s") from None
                select.select([], [self.sock], [], deadline - now)

    # -- receiving -----------------------------------------------------------------------
    def readable(self, timeout_s: float) -> bool:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        return bool(r)

    def receive(self, timeout_s: float = 0.0) -> list:
        """Messages from whatever arrives within ``timeout_s`` (one ``recv``).

        Returns the valid messages in order (``UNKNOWN_*`` included, counted); bad data is
        counted and dropped.  Raises :class:`LinkClosed` on end of file or a socket error.
        """
        if self.closed:
            raise LinkClosed("link already closed")
        data = None
        try:
            if self.spin_s > 0.0 and timeout_s > 0.0:
                start = time.perf_counter()
                end = start + min(self.spin_s, timeout_s)
                recv = self.sock.recv
                while data is None:
                    try:
                        data = recv(RECV_CHUNK)
                    except BlockingIOError:
                        if time.perf_counter() >= end:
                            break
                timeout_s -= time.perf_counter() - start
            if data is None:
                if not self.readable(timeout_s):
                    return []
                data = self.sock.recv(RECV_CHUNK)
        except BlockingIOError:
            return []
        except OSError as exc:
            self.close()
            raise LinkClosed(f"receive failed: {exc}") from None
        if not data:
            self.close()
            raise LinkClosed("peer closed the connection")
        return self.feed(data)

    def feed(self, data: bytes) -> list:
        """Parse bytes that arrived by other means; see :meth:`receive`."""
        out = self.parser.feed(data)
        if out:
            self.received_any = True
        return out

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self.sock.close()
            except OSError:
                pass


def tcp_listen(host: str, port: int, *, bound: socket.socket | None = None) -> socket.socket:
    """A listening TCP socket (``SO_REUSEADDR``, non-blocking accept, backlog 1).

    ``bound``: a socket already bound (:func:`reserve_tcp_port`), put in listening mode
    instead of binding a new one on ``host:port``.
    """
    if bound is not None:
        bound.listen(1)
        bound.setblocking(False)
        return bound
    s = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        s.bind((host, port))
    except OSError as exc:
        s.close()
        raise ConfigError(f"--listen tcp:{host}:{port}: cannot bind ({exc.strerror})") from None
    s.listen(1)
    s.setblocking(False)
    return s


def reserve_tcp_port(host: str = "127.0.0.1") -> socket.socket:
    """A TCP socket bound to a free port of ``host`` and not listening yet.

    The port is ours from now on (no ``SO_REUSEADDR``, so no other socket can bind it), and
    connects to it are refused until a bridge listens on it: hand it to
    :class:`hil.bridge.HilBridge` (``listener=``).  Its port: ``sock.getsockname()[1]``.
    """
    s = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind((host, 0))
    except OSError as exc:
        s.close()
        raise ConfigError(f"host = {host!r}: cannot bind a TCP port there ({exc.strerror})") from None
    return s


def parse_endpoint(text: str, default_scheme: str, default_host: str, default_port: int,
                   name: str) -> tuple[str, str, int]:
    """``[scheme:]host:port`` -> (scheme, host, port); e.g. ``tcp:127.0.0.1:4560``."""
    parts = text.split(":")
    scheme = default_scheme
    if parts and parts[0] in ("tcp", "udp", "tcpin", "udpout", "udpin"):
        scheme = parts.pop(0)
    try:
        if len(parts) == 1:
            host, port = (parts[0] or default_host), default_port
            if parts[0].isdigit():
                host, port = default_host, int(parts[0])
        elif len(parts) == 2:
            host, port = parts[0] or default_host, int(parts[1])
        else:
            raise ValueError
        if not 0 <= port <= 65535:
            raise ValueError
    except ValueError:
        raise ConfigError(f"{name} = {text!r}: expected [{default_scheme}:]HOST:PORT, e.g. "
                          f"{default_scheme}:{default_host}:{default_port}") from None
    return scheme, host, port


def is_loopback(host: str) -> bool:
    """Whether ``host`` names only this machine (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
