"""Message authentication on the LCM bus: a per-deployment key and an HMAC.

LCM has no authentication: any process that can reach the multicast group
can publish an ``exo_command`` or an ``exo_status``. So every message
carries, as its last field ``tag``, an HMAC-SHA256 (Python's ``hmac`` and
``hashlib``) with a key that only the operator's two processes have::

    tag = HMAC-SHA256(key, DOMAIN + encoded message without its last 32 bytes)

(``DOMAIN`` names the project and the protocol version, so a tag made for
another purpose with the same key never verifies here; the message's own
lcm fingerprint, its first 8 bytes, tells a status from a command). A
message whose tag does not verify is counted and ignored by the other side
(:mod:`~exo_drake.hardware.link`, :mod:`~exo_drake.hardware.robot_safety`);
replay protection comes from the sessions and sequence numbers the tag
covers. The threat model is ``docs/security.md``.

The key: 32 random bytes (``secrets.token_bytes``) written as 64 hex digits
on one line to a file that only its owner can read or write, as SROS2 keeps
its keystore and ssh its private keys: :func:`load_key_file` refuses a key
file with any group or other permission bit, one owned by another user, or
one that is not a regular file. ``exo-drake keygen FILE`` makes one
(:func:`generate_key_file`, mode 0600, never over an existing file); copy it
to the robot's computer over a channel you trust (``scp``).

:class:`MessageAuth` signs and verifies; ``MessageAuth.insecure()`` is the
explicit choice of no key (``--insecure``): tags are zeros and nothing is
checked, and every log of a side running so says so.
``MessageAuth.ephemeral()`` is a random key held in memory only, for the
one-process lockstep run.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from pathlib import Path

KEY_BYTES = 32
TAG_BYTES = 32
DOMAIN = b"exo_drake/lcm/v1\0"
_ZERO_TAG = bytes(TAG_BYTES)
_MAX_KEY_FILE = 4096


class AuthError(ValueError):
    """A key file that cannot be used (one line naming the file and why)."""


def new_session() -> int:
    """A random, non-zero session number (int63: fits the int64 fields)."""
    while True:
        s = secrets.randbits(63)
        if s:
            return s


def generate_key_file(path: str | Path) -> Path:
    """Write a new random key to ``path``, readable and writable by its
    owner only (0600); :class:`AuthError` if ``path`` exists or cannot be
    written."""
    path = Path(path)
    text = (f"# exo_drake LCM message key ({KEY_BYTES * 8}-bit HMAC-SHA256; "
            "keep it secret: anyone who has it can command the exo)\n"
            f"{secrets.token_hex(KEY_BYTES)}\n").encode()
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise AuthError(f"key file {path}: already exists (never "
                        "overwritten; remove it first to replace the key)")
    except OSError as e:
        raise AuthError(f"key file {path}: cannot create ({e.strerror or e})")
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, text)
        os.fsync(fd)
    except OSError as e:
        os.close(fd)
        path.unlink(missing_ok=True)
        raise AuthError(f"key file {path}: cannot write ({e.strerror or e})")
    os.close(fd)
    return path


def load_key_file(path: str | Path) -> bytes:
    """The key in ``path`` (module doc); :class:`AuthError` naming the file
    for a missing or unreadable file, permissions for group or others, an
    owner other than this user, or content that is not one key."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as e:
        raise AuthError(f"key file {path}: {e.strerror or e}")
    if not stat.S_ISREG(st.st_mode):
        raise AuthError(f"key file {path}: not a regular file")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise AuthError(f"key file {path}: permissions {mode:04o} let group "
                        f"or others read or change it; chmod 600 {path}")
    if st.st_uid != os.geteuid():
        raise AuthError(f"key file {path}: owned by uid {st.st_uid}, not by "
                        f"this user (uid {os.geteuid()})")
    if st.st_size > _MAX_KEY_FILE:
        raise AuthError(f"key file {path}: {st.st_size} bytes, not a key "
                        "file (made by `exo-drake keygen FILE`)")
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as e:
        raise AuthError(f"key file {path}: cannot read "
                        f"({getattr(e, 'strerror', None) or e})")
    lines = [ln.strip() for ln in text.splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    try:
        if len(lines) != 1:
            raise ValueError
        key = bytes.fromhex(lines[0])
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise AuthError(f"key file {path}: expected one line of "
                        f"{2 * KEY_BYTES} hex digits (made by `exo-drake "
                        "keygen FILE`)")
    return key


class MessageAuth:
    """Signs and verifies encoded exo messages (module doc).

    ``key`` None: insecure (sign writes a zero tag, verify accepts
    anything); prefer the named constructors."""

    def __init__(self, key: bytes | None, *, source: str = "") -> None:
        if key is not None and len(key) != KEY_BYTES:
            raise AuthError(f"key: must be {KEY_BYTES} bytes, got {len(key)}")
        self._key = key
        self.source = source

    @classmethod
    def from_key_file(cls, path: str | Path) -> "MessageAuth":
        return cls(load_key_file(path), source=str(path))

    @classmethod
    def insecure(cls) -> "MessageAuth":
        return cls(None, source="--insecure")

    @classmethod
    def ephemeral(cls) -> "MessageAuth":
        return cls(secrets.token_bytes(KEY_BYTES), source="in-memory key")

    @property
    def secure(self) -> bool:
        return self._key is not None

    def describe(self) -> str:
        """One phrase for the logs."""
        if not self.secure:
            return ("INSECURE (--insecure): messages are not authenticated; "
                    "anyone on the bus can command the exo")
        return f"authenticated (HMAC-SHA256, key from {self.source})"

    def _tag(self, body: bytes) -> bytes:
        return hmac.new(self._key, DOMAIN + body, hashlib.sha256).digest()

    def sign(self, data: bytes) -> bytes:
        """``data`` (an encoded message ending in its 32-byte tag) with the
        tag set: the bytes to publish."""
        data = bytes(data)
        if len(data) < TAG_BYTES + 8:
            raise ValueError(f"sign: {len(data)} bytes is not an encoded "
                             "exo message")
        body = data[:-TAG_BYTES]
        return body + (self._tag(body) if self.secure else _ZERO_TAG)

    def sign_message(self, msg) -> bytes:
        """``msg`` (an ``exo_status`` / ``exo_command``) encoded and signed;
        its ``tag`` field is set to the tag."""
        msg.tag = _ZERO_TAG
        data = self.sign(msg.encode())
        msg.tag = data[-TAG_BYTES:]
        return data

    def verify(self, data: bytes) -> str | None:
        """``None`` if ``data`` is authentic (always, insecure), else why
        not: ``"untagged"`` (a zero tag or none) or ``"bad tag"``."""
        if not self.secure:
            return None
        if len(data) < TAG_BYTES + 8:
            return "untagged"
        body, tag = data[:-TAG_BYTES], data[-TAG_BYTES:]
        if tag == _ZERO_TAG:
            return "untagged"
        if not hmac.compare_digest(tag, self._tag(body)):
            return "bad tag"
        return None
