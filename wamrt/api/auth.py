"""The control token: a random secret in ``[auth] token_file`` (mode 0600) that every state-changing RPC
must carry."""

from __future__ import annotations

import hmac
import os
import secrets
from pathlib import Path


def token_path(token_file: str) -> Path:
    return Path(os.path.expanduser(token_file))


def read_or_create_token(token_file: str) -> str:
    """The token in ``token_file``, created (32 random bytes, hex, mode 0600) if missing."""
    p = token_path(token_file)
    if p.exists():
        tok = p.read_text().strip()
        if tok:
            return tok
    p.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    tok = secrets.token_hex(32)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(tok + "\n")
    os.chmod(p, 0o600)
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
