"""Ground commands worth obeying: fresh, in order, bounded, and signed where a key is set.

A command is one JSON object, published (never retained) on `{prefix}/v1/{id}/cmd`:

    {"command": "land", "vehicle": "uav1", "t": 1765880000.25, "seq": 1765880000250000}

`t` is when it was sent (Unix time, s): older than `max_age_s` (plus the allowed clock skew), or
more than the skew ahead, it is stale. `seq` is an integer greater than the last one this
companion accepted (the `companion command` publisher uses the microsecond clock, so it never
needs to remember one). With a shared key (HMAC-SHA256, for a broker that cannot be trusted)
the command travels as its exact text, signed:

    {"signed": "<the command's JSON text>", "hmac": "<hex HMAC-SHA256(key, UTF-8 of that text)>"}

and anything unsigned or wrongly signed is refused. The raw payload is bounded in bytes and
in nesting depth before it is decoded (companion.bounded). Bounds live in params/ground.yaml.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from companion.bounded import BoundError, loads
from mtcommon.data import params_dir
from mtcommon.yamlio import FileError, read_yaml, validated

COMMANDS = ("hold", "land", "abort")
MIN_KEY_BYTES = 16
MAX_KEY_BYTES = 4096
MAX_SEQ = 2**63 - 1


class Refused(ValueError):  # noqa: N818 - a verdict, not an error
    """A command not obeyed; the message is the reason published with `command_refused`."""


class _Policy(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    max_age_s: float = Field(gt=0, le=300)
    clock_skew_s: float = Field(ge=0, le=60)
    max_payload_bytes: int = Field(ge=256, le=1 << 20)
    max_depth: int = Field(ge=2, le=64)


class _PolicyFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    commands: _Policy


@dataclass(frozen=True)
class CommandPolicy:
    max_age_s: float = 5.0
    clock_skew_s: float = 1.0
    max_payload_bytes: int = 4096
    max_depth: int = 4


def load_policy(path: Path | None = None) -> CommandPolicy:
    p = path or params_dir() / "ground.yaml"
    data, root = read_yaml(p)
    c = validated(_PolicyFile, data, p, root, "expected a mapping with `commands:`").commands
    return CommandPolicy(c.max_age_s, c.clock_skew_s, c.max_payload_bytes, c.max_depth)


def read_key(file: str | Path | None = None, env: str | None = None) -> bytes | None:
    """The shared key: a file's bytes (surrounding whitespace stripped) or an environment
    variable's UTF-8 text; None if neither is given. Too short or too long is refused."""
    if file is not None and env is not None:
        raise ValueError("give the key as a file or an environment variable, not both")
    if file is not None:
        p = Path(file)
        try:
            with p.open("rb") as f:
                key = f.read(MAX_KEY_BYTES + 1).strip()
        except OSError as exc:
            raise FileError(f"{p}: cannot read the key: {exc.strerror or exc}") from None
        where = str(p)
    elif env is not None:
        text = os.environ.get(env)
        if text is None:
            raise ValueError(f"the key's environment variable {env} is not set")
        key, where = text.strip().encode(), f"${env}"
    else:
        return None
    if not MIN_KEY_BYTES <= len(key) <= MAX_KEY_BYTES:
        raise ValueError(f"{where}: a key must be {MIN_KEY_BYTES} to {MAX_KEY_BYTES} bytes, this "
                         f"is {len(key)} (make one: openssl rand -hex 32 > key)")
    return key


def signature(key: bytes, text: str) -> str:
    return hmac.new(key, text.encode("utf-8"), hashlib.sha256).hexdigest()


def encode(command: str, vehicle: str, t: float, seq: int, key: bytes | None = None) -> bytes:
    """A well-formed command payload (signed if a key is given)."""
    if command not in COMMANDS:
        raise ValueError(f"unknown command {command!r} ({', '.join(COMMANDS)})")
    text = json.dumps({"command": command, "vehicle": vehicle, "t": t, "seq": seq})
    if key is None:
        return text.encode()
    return json.dumps({"signed": text, "hmac": signature(key, text)}).encode()


@dataclass
class CommandCheck:
    """Checks one vehicle's incoming commands; remembers the last accepted seq (replays)."""

    vehicle: str
    policy: CommandPolicy
    key: bytes | None = None
    last_seq: int | None = None

    def check(self, payload: bytes | bytearray, now: float) -> tuple[str, int]:
        """(command, seq) of an acceptable payload, or Refused with the reason. Accepting
        advances last_seq: call it once per message."""
        p = self.policy
        try:
            doc = loads(payload, "payload", max_bytes=p.max_payload_bytes, max_depth=p.max_depth)
        except BoundError as exc:
            raise Refused(str(exc)) from None
        if not isinstance(doc, dict):
            raise Refused("not a JSON object with command, vehicle, t and seq")
        if self.key is not None:
            doc = self._verified(doc)
        elif "signed" in doc:
            raise Refused("signed, but this companion has no key to check it with")
        command, seq = self._fields(doc, now)
        self.last_seq = seq
        return command, seq

    def _verified(self, doc: dict[str, Any]) -> Any:
        text, mac = doc.get("signed"), doc.get("hmac")
        if not isinstance(text, str) or not isinstance(mac, str):
            raise Refused("unsigned: this companion obeys only commands signed with its key")
        assert self.key is not None
        try:
            expected = signature(self.key, text)
        except UnicodeEncodeError:
            raise Refused("signed text is not valid Unicode") from None
        if not hmac.compare_digest(expected, mac.lower()):
            raise Refused("wrong signature")
        try:
            inner = loads(text.encode("utf-8"), "signed command",
                          max_bytes=self.policy.max_payload_bytes, max_depth=self.policy.max_depth)
        except BoundError as exc:
            raise Refused(str(exc)) from None
        if not isinstance(inner, dict):
            raise Refused("signed text is not a JSON object")
        return inner

    def _fields(self, doc: dict[str, Any], now: float) -> tuple[str, int]:
        command, t, seq = doc.get("command"), doc.get("t"), doc.get("seq")
        vehicle = doc.get("vehicle")
        if command not in COMMANDS:
            raise Refused(f"unknown command {str(command)[:40]!r} ({', '.join(COMMANDS)})")
        if not isinstance(vehicle, str):
            raise Refused("no vehicle (the name of the vehicle it is for)")
        if vehicle != self.vehicle:
            raise Refused(f"for vehicle {str(vehicle)[:40]!r}, this is {self.vehicle!r}")
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
            raise Refused("no time t (Unix s)")
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= MAX_SEQ:
            raise Refused(f"no sequence number seq (an integer 0 to {MAX_SEQ})")
        age, p = now - t, self.policy
        if age > p.max_age_s + p.clock_skew_s:
            raise Refused(f"stale: sent {age:.1f} s ago (bound {p.max_age_s:g} s + "
                          f"{p.clock_skew_s:g} s of clock skew)")
        if age < -p.clock_skew_s:
            raise Refused(f"from the future: t is {-age:.1f} s ahead (bound "
                          f"{p.clock_skew_s:g} s of clock skew)")
        if self.last_seq is not None and seq <= self.last_seq:
            raise Refused(f"replayed: seq {seq} is not greater than the last accepted "
                          f"{self.last_seq}")
        return str(command), seq
