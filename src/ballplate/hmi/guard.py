"""What the HMI server lets in, checked before NiceGUI sees a request (an ASGI middleware).

- ``Host`` must be one of the names the server answers to (loopback names, the bound address, and
  any ``--allow-host``): else 421, which defeats DNS rebinding.
- An ``Origin``, when a browser sends one, must be this server's own: else 403, so no other web page
  can drive the simulation (a cross-site ``fetch``, a form, ``navigator.sendBeacon``).
- ``POST /api/control`` takes ``application/json`` only (415 otherwise; forms and ``text/plain`` are
  what a cross-site page can send without asking) and at most ``MAX_BODY`` bytes (413).
- With a token (required beyond loopback), every request, the page's websocket included, must carry
  it: ``?token=`` once (the page then keeps it in a cookie, and a page opened with it is redirected to
  its address without it, so it leaves the address bar and the history), the cookie, or
  ``Authorization: Bearer``. The request passed on has the token taken out of its query string (so no
  log behind the guard can write it). The token is compared as bytes in constant time (any text is refused
  cleanly, none raises).
- A request that repeats a header these rules read (Host, Origin, Content-Type, Content-Length,
  Authorization, Cookie) is refused (400): which copy counts would otherwise be the server's guess.
- Every answer forbids framing (``X-Frame-Options: DENY``, CSP ``frame-ancestors 'none'``): another
  page cannot show the HMI in a frame and steer a click into it.
- At most ``max_pages`` pages live at once (each holds its controls on the server until its tab
  closes, or until it is pruned for never connecting): one more ``GET /`` is answered 503, so page
  loads in a loop cannot grow the server's memory without bound.

Answers never echo the request back.
"""

from __future__ import annotations

import hmac
import json
from http.cookies import SimpleCookie
from urllib.parse import parse_qs, urlsplit

MAX_BODY = 4096        # bytes: a control request is a few dozen
MAX_PAGES = 32         # pages held at once (a page costs the server about 0.3 MB until it is let go)
COOKIE = "ballplate_token"
CHECKED_HEADERS = ("host", "origin", "content-type", "content-length", "authorization", "cookie")
NO_FRAMES = [(b"x-frame-options", b"DENY"), (b"content-security-policy", b"frame-ancestors 'none'")]
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def _hostname(host_header: str) -> str:
    h = host_header.strip().lower()
    if h.startswith("["):                     # [::1]:8080
        return h[1:h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


class Guard:
    """ASGI middleware enforcing the rules of the module docstring."""

    def __init__(self, app, *, allowed_hosts, token: str | None = None, max_body: int = MAX_BODY,
                 pages_open=None, max_pages: int = MAX_PAGES):
        self.app = app
        self.allowed = {h.lower().strip("[]") for h in allowed_hosts}
        self.token = token
        self.max_body = max_body
        self.pages_open = pages_open     # () -> how many pages the server holds now
        self.max_pages = max_pages

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        if scope["type"] == "http":
            send = _adding_headers(send, NO_FRAMES)
        names = [k.decode("latin-1").lower() for k, _ in scope.get("headers", [])]
        if any(names.count(h) > 1 for h in CHECKED_HEADERS):
            return await self._refuse(scope, send, 400, "headers: a checked header (host, origin, content-type, "
                                      "content-length, authorization, cookie) is repeated")
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        host = headers.get("host", "")
        if _hostname(host) not in self.allowed:
            return await self._refuse(scope, send, 421, "host: this server does not answer to that name")
        origin = headers.get("origin")
        if origin is not None:
            o = urlsplit(origin)
            if o.scheme not in ("http", "https") or o.netloc.lower() != host.lower():
                return await self._refuse(scope, send, 403, "origin: requests from other web pages are refused")
        set_cookie = False
        if self.token is not None:
            given = self._token_of(scope, headers)
            if given is None or not hmac.compare_digest(given.encode("utf-8", "surrogatepass"),
                                                        self.token.encode("utf-8")):
                return await self._refuse(scope, send, 401, "token: missing or wrong (open the URL the server printed)")
            set_cookie = COOKIE not in self._cookies(headers)
            if (scope["type"] == "http" and scope["method"] == "GET" and scope["path"] == "/"
                    and "token" in parse_qs(scope.get("query_string", b"").decode("latin-1"))):
                return await self._redirect_home(send)
            # what is behind never sees the token: NiceGUI writes a 404's whole URL to its log
            scope = dict(scope, query_string=_without_token(scope.get("query_string", b"")))
        if (self.pages_open is not None and scope["type"] == "http" and scope["method"] == "GET"
                and scope["path"] == "/" and self.pages_open() >= self.max_pages):
            return await self._refuse(scope, send, 503, f"pages: at most {self.max_pages} open at once; close a "
                                      "tab (a closed one is let go after a few seconds)")
        if scope["type"] == "http" and scope["method"] == "POST" and scope["path"] == "/api/control":
            ctype = headers.get("content-type", "").split(";")[0].strip().lower()
            if ctype != "application/json":
                return await self._refuse(scope, send, 415, "content-type: only application/json is accepted")
            try:
                if int(headers.get("content-length", "0")) > self.max_body:
                    return await self._refuse(scope, send, 413, f"body: at most {self.max_body} bytes")
            except ValueError:
                return await self._refuse(scope, send, 400, "content-length: not a number")
            body, more = b"", True
            while more:
                msg = await receive()
                body += msg.get("body", b"")
                more = msg.get("more_body", False)
                if len(body) > self.max_body:
                    return await self._refuse(scope, send, 413, f"body: at most {self.max_body} bytes")

            async def replay():
                return {"type": "http.request", "body": body, "more_body": False}
            receive = replay
        if set_cookie and scope["type"] == "http":
            send = _adding_headers(send, [self._cookie()])
        return await self.app(scope, receive, send)

    # --- helpers ------------------------------------------------------------------------------------
    @staticmethod
    def _cookies(headers) -> dict:
        c = SimpleCookie()
        try:
            c.load(headers.get("cookie", ""))
        except Exception:
            return {}
        return {k: m.value for k, m in c.items()}

    def _token_of(self, scope, headers) -> str | None:
        q = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token")
        if q:
            return q[0]
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip()
        return self._cookies(headers).get(COOKIE)

    def _cookie(self) -> tuple[bytes, bytes]:
        """The Set-Cookie header that keeps the token for the page's later requests and its socket."""
        return b"set-cookie", f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Strict".encode("latin-1")

    async def _redirect_home(self, send):
        """The page opened with ``?token=``: set the cookie and send the browser to ``/`` without it."""
        await send({"type": "http.response.start", "status": 303,
                    "headers": [(b"location", b"/"), self._cookie(), (b"cache-control", b"no-store"),
                                (b"referrer-policy", b"no-referrer"), (b"content-length", b"0")]})
        await send({"type": "http.response.body", "body": b""})

    @staticmethod
    async def _refuse(scope, send, status: int, message: str):
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})
            return
        body = json.dumps({"error": message}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


def _without_token(query: bytes) -> bytes:
    """The query string with its ``token`` parameters taken out (the rest as it was)."""
    parts = [p for p in query.split(b"&") if p and p.split(b"=", 1)[0] != b"token"]
    return b"&".join(parts)


def _adding_headers(send, headers):
    """``send`` with ``headers`` added to every response's start (those the response does not set)."""
    async def wrapped(msg):
        if msg["type"] == "http.response.start":
            have = {k.lower() for k, _ in msg.get("headers", [])}
            msg = dict(msg, headers=list(msg.get("headers", [])) + [h for h in headers if h[0] not in have])
        await send(msg)
    return wrapped
