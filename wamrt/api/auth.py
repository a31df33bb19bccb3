"""The control token: a random secret in ``[auth] token_file`` (mode 0600) that every state-changing RPC
must carry."""

from __future__ import annotations

import contextlib
import hmac
import os
import secrets
from pathlib import Path


def token_path(token_file: str) -> Path:
    return Path(os.path.expanduser(token_file))


def read_or_create_token(token_file: str) -> str:
    """The token in ``token_file``, created (32 random bytes, hex, mode 0600) if missing.

    Creation is atomic (a private temporary file hard-linked into place), so processes starting together
    (daemon and emulator) agree on one token."""
    p = token_path(token_file)
    tok = read_token(token_file)
    if tok:
        return tok
    p.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    tok = secrets.token_hex(32)
    tmp = p.with_name(f".{p.name}.{os.getpid()}.{secrets.token_hex(4)}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(tok + "\n")
        os.chmod(tmp, 0o600)
        try:
            os.link(tmp, p)
        except FileExistsError:  # another process won the race (or left an empty file): use its token
            existing = read_token(token_file)
            if existing:
                return existing
            os.replace(tmp, p)
            return tok
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return tok


def read_token(token_file: str) -> str | None:
    """The token, or None if the file is missing or empty (read-only clients)."""
    p = token_path(token_file)
    try:
        tok = p.read_text().strip()
    except OSError:
        return None
    return tok or None


def check_token(expected: str, given: object) -> bool:
    """Constant-time comparison; anything but a matching string is refused."""
    return isinstance(given, str) and hmac.compare_digest(expected.encode(), given.encode())
