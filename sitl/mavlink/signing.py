"""MAVLink 2 message signing as PX4 does it: one secret key for every link, SETUP_SIGNING, replays refused.

PX4 (src/modules/mavlink/mavlink_sign_control.cpp, docs.px4.io "MAVLink Message Signing"): with no
key, signing is off and everything is accepted; with a key, every outgoing message is signed and
an incoming message must carry a valid signature, except HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE and
COLLISION. SETUP_SIGNING sets the key (and the timestamp); a blank key (all zero, timestamp 0)
switches signing off and is refused unless signed. While a key is active an unsigned SETUP_SIGNING
is not in the allow-list, so changing the key needs the current one. The key lives in a file
(PX4: the SD card's mavlink/mavlink-signing-key.bin, 32 key bytes then the uint64 timestamp).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KEY_BYTES = 32
PX4_FILE_BYTES = KEY_BYTES + 8  # key, then the timestamp as little-endian uint64 (PX4's format)
EPOCH_2015 = 1420070400.0  # s, Unix time of 2015-01-01 00:00 UTC: MAVLink's signing epoch
TICKS_PER_S = 100_000  # a signing timestamp counts 10 microseconds
NEW_STREAM_WINDOW = 60 * TICKS_PER_S  # MAVLink: a new stream may start at most 1 minute behind
MAX_STREAMS = 256  # (link id, system, component) replay records kept; only valid signatures add one
UNSIGNED_ALLOWED = frozenset({"HEARTBEAT", "RADIO_STATUS", "ADSB_VEHICLE", "COLLISION"})
_SIGNED = 0x01  # MAVLink 2 incompat flag: a 13-byte signature follows the checksum
_SIGNATURE_BYTES = 13  # link id (1), timestamp (6), signature (6)
_MAX_FILE_BYTES = 4096  # a key file is at most a few lines of hex; anything bigger is not one


class KeyFileError(ValueError):
    """A --signing-key file that is not a key: the message names the file and what is wrong."""


def now_ticks() -> int:
    """The current signing timestamp from the wall clock (10 us units since 2015)."""
    return int((time.time() - EPOCH_2015) * TICKS_PER_S)


def read_key_file(path: Path) -> tuple[bytes, int] | None:
    """(key, timestamp) from a key file; None if the file does not exist (signing off).

    Three formats: PX4's own 40 bytes (key, then uint64 timestamp, little endian), the 32 key
    bytes alone, or the key as 64 hexadecimal digits (whitespace around them ignored).
    """
    try:
        with path.open("rb") as f:
            raw = f.read(_MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise KeyFileError(f"signing key {path}: cannot read: {exc.strerror or exc}") from exc
    if len(raw) > _MAX_FILE_BYTES:
        raise KeyFileError(f"signing key {path}: larger than {_MAX_FILE_BYTES} bytes, not a key")
    if len(raw) == PX4_FILE_BYTES:
        return raw[:KEY_BYTES], int(struct.unpack("<Q", raw[KEY_BYTES:])[0])
    if len(raw) == KEY_BYTES:
        return raw, 0
    text = raw.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii")), 0
        except (UnicodeDecodeError, ValueError):
            pass
    raise KeyFileError(f"signing key {path}: {len(raw)} bytes; expected 32 key bytes, PX4's "
                       f"40-byte key file (key + uint64 timestamp) or 64 hex digits")


def is_signed(msg: Any) -> bool:
    """Whether a parsed message arrived as a signed MAVLink 2 frame."""
    buf = msg.get_msgbuf()
    return len(buf) > _SIGNATURE_BYTES and buf[0] == 0xFD and bool(buf[2] & _SIGNED)


def write_key_file(path: Path, key: bytes, timestamp: int) -> None:
    """Store key and timestamp in PX4's 40-byte format, readable by the owner only."""
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(key + struct.pack("<Q", timestamp))
    os.replace(tmp, path)


class SigningKey:
    """The vehicle's one signing key, shared by its links (PX4: one key file for all of them)."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = path
        self.key: bytes | None = None
        self.timestamp = 0  # the last timestamp sent or accepted, 10 us ticks since 2015
        stored = read_key_file(path) if path is not None else None
        if stored is not None:
            self._set(*stored)

    @property
    def active(self) -> bool:
        return self.key is not None

    def _set(self, key: bytes, timestamp: int) -> None:
        blank = timestamp == 0 and not any(key)  # PX4: an all-zero key and timestamp = no key
        self.key = None if blank else bytes(key)
        self.timestamp = 0 if blank else timestamp

    def setup(self, key: bytes, timestamp: int, signed: bool) -> str:
        """SETUP_SIGNING as PX4's check_for_signing: what happened, in words for the log.

        The file is written first (PX4 main does so too): a key that could not be stored is
        not used, so the vehicle and its file never disagree. Raises OSError if it cannot.
        """
        blank = timestamp == 0 and not any(key)
        if blank and self.key is None:
            return "signing already off"
        if blank and not signed:
            return "blank key refused: SETUP_SIGNING must be signed to switch signing off"
        if self.path is not None:  # PX4 writes the SD card's key file; without one, memory only
            write_key_file(self.path, bytes(key), timestamp)
        self._set(key, timestamp)
        return "signing switched off" if blank else "signing key set"

    def next_timestamp(self) -> int:
        """A timestamp for the next outgoing packet: never behind the clock, always increasing."""
        self.timestamp = max(self.timestamp + 1, now_ticks())
        return self.timestamp


@dataclass
class SignatureCheck:
    """One link's incoming check: signature, then the timestamp against replays per stream."""

    key: SigningKey
    refused: dict[str, int] = field(default_factory=dict)  # reason -> count
    _streams: OrderedDict[tuple[int, int, int], int] = field(default_factory=OrderedDict)

    def refusal(self, msg: Any) -> str | None:
        """None if `msg` may be acted on, else why it is refused (and counted)."""
        reason = self._reason(msg)
        if reason is not None:
            self.refused[reason] = self.refused.get(reason, 0) + 1
        return reason

    def _reason(self, msg: Any) -> str | None:
        key = self.key.key
        if key is None:
            return None
        if not is_signed(msg):
            return None if msg.get_type() in UNSIGNED_ALLOWED else "unsigned"
        buf = bytes(msg.get_msgbuf())
        expected = hashlib.sha256(key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, buf[-6:]):
            return "bad signature"
        # the signature is checked first, so that a forged packet cannot poison the records
        link_id = buf[-_SIGNATURE_BYTES]
        stamp = int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, msg.get_srcSystem(), msg.get_srcComponent())
        last = self._streams.get(stream)
        if last is not None and stamp <= last:
            return "replayed (timestamp not newer)"
        if last is None and stamp + NEW_STREAM_WINDOW < self.key.timestamp:
            return "too old (new stream over a minute behind)"
        self._streams[stream] = stamp
        self._streams.move_to_end(stream)
        if len(self._streams) > MAX_STREAMS:
            self._streams.popitem(last=False)
        self.key.timestamp = max(self.key.timestamp, stamp)  # as the MAVLink C library does
        return None
