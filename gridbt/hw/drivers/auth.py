"""HTTP authentication for cameras: the strongest scheme a 401 offers, never a leaked secret.

A 401 may offer several schemes, in one `WWW-Authenticate` header or several (joined
with commas); gridbt takes Digest when it is offered, whatever the order, and Basic only
over https unless the mission allows it (`allow_basic: true`), since Basic over plain
http sends the password readable to anyone on the network. The password lives in a
`Secret` whose repr is `***`, and URLs are shown without their userinfo.
"""

from __future__ import annotations

import re
from typing import Any
from urllib.parse import urlsplit

from requests.auth import AuthBase, HTTPBasicAuth, HTTPDigestAuth

from gridbt.errors import CameraError

_TOKEN = re.compile(r"[A-Za-z0-9!#$%&'*+.^_`|~-]+")


class Secret:
    """Holds a password; its repr and str are '***' so dumps, traces and logs cannot leak it."""

    __slots__ = ("_value",)

    def __init__(self, value: str) -> None:
        self._value = value

    def reveal(self) -> str:
        """The password itself, for the auth handler only."""
        return self._value

    def __repr__(self) -> str:
        return "***"

    __str__ = __repr__


def redact_url(url: str) -> str:
    """The URL with any `user:password@` replaced by `***@` (for messages)."""
    return re.sub(r"^([A-Za-z][A-Za-z0-9+.-]*://)[^/?#]*@", r"\1***@", str(url))


def _items(header: str) -> list[str]:
    """Split at commas outside quoted strings."""
    out, cur, quoted, i = [], [], False, 0
    while i < len(header):
        c = header[i]
        if c == "\\" and quoted and i + 1 < len(header):
            cur.append(header[i:i + 2])
            i += 2
            continue
        if c == '"':
            quoted = not quoted
        if c == "," and not quoted:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(c)
        i += 1
    out.append("".join(cur))
    return [s.strip() for s in out if s.strip()]


def challenges(header: str) -> dict[str, str]:
    """{scheme (lower case): its parameters as text} of a WWW-Authenticate value.

    `Basic realm="a", Digest realm="b", nonce="n"` → {"basic": 'realm="a"',
    "digest": 'realm="b", nonce="n"'}. An item that starts with a token not followed by
    `=` opens a new challenge; the others are parameters of the current one."""
    out: dict[str, list[str]] = {}
    current: str | None = None
    for item in _items(header[:8192]):
        m = _TOKEN.match(item)
        rest = item[m.end():] if m else item
        if m and not rest.lstrip().startswith("="):
            current = m.group(0).lower()
            out.setdefault(current, [])
            if rest.strip():
                out[current].append(rest.strip())
        elif current is not None:
            out[current].append(item)
    return {k: ", ".join(v) for k, v in out.items()}


class DigestAuth(HTTPDigestAuth):
    """requests' Digest auth, fed only the Digest challenge when a 401 offers several."""

    def handle_401(self, r: Any, **kwargs: Any) -> Any:
        offered = challenges(r.headers.get("www-authenticate", ""))
        if "digest" in offered:
            r.headers["www-authenticate"] = "Digest " + offered["digest"]
        return super().handle_401(r, **kwargs)


def choose_auth(header: str, *, user: str | None, password: Secret | None, url: str,
                allow_basic: bool, password_env: str | None) -> tuple[str, AuthBase]:
    """(scheme, handler) for a 401's challenge, or CameraError saying what to fix."""
    host = urlsplit(url).netloc.rsplit("@", 1)[-1]
    offered = challenges(header)
    scheme = "digest" if "digest" in offered else "basic" if "basic" in offered else None
    if scheme is None:
        first = next(iter(offered), "") or "no WWW-Authenticate header"
        raise CameraError(f"camera at {host} asks for an unsupported authentication "
                          f"({first[:40]})")
    if scheme == "basic" and not url.lower().startswith("https:") and not allow_basic:
        raise CameraError(f"camera at {host} offers only Basic authentication, which over "
                          "plain http sends the password readable; use https, or set "
                          "hardware.camera.allow_basic: true to accept that")
    if not user or password is None:
        where = f"the environment variable {password_env}" if password_env else "a password"
        raise CameraError(f"camera at {host} asks for credentials ({scheme.title()}); set "
                          f"hardware.camera.user and {where}")
    handler = DigestAuth if scheme == "digest" else HTTPBasicAuth
    return scheme, handler(user, password.reveal())
