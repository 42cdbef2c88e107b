"""API keys and roles.

A key is a random 32-byte URL-safe token (``wp_`` prefix); only its SHA-256 digest is
stored. A plain hash (no salt, no slow KDF) is adequate because the token has 256 bits of
entropy: brute force and rainbow tables are hopeless, and the lookup stays one indexed query.

Roles form a hierarchy ``reader < uploader < planner < admin``: a route declares the lowest
role it needs and any higher role may call it.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from enum import StrEnum


class Role(StrEnum):
    reader = "reader"
    uploader = "uploader"
    planner = "planner"
    admin = "admin"

    @property
    def rank(self) -> int:
        return _RANK[self]

    def allows(self, needed: Role | str) -> bool:
        """True when this role may do what *needed* may (hierarchy)."""
        return self.rank >= Role(needed).rank


_RANK = {Role.reader: 0, Role.uploader: 1, Role.planner: 2, Role.admin: 3}

TOKEN_PREFIX = "wp_"


def new_token() -> str:
    """A fresh API key (shown once, never stored)."""
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def hash_token(token: str) -> str:
    """Hex SHA-256 digest of a token (what the database stores)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def same_hash(a: str, b: str) -> bool:
    return hmac.compare_digest(a, b)
