"""A small web page for human-in-the-loop correction (Hi-RAGrasp 2.4), served from the standard library.

``tograsp memory serve --from RUN --db memory.db`` opens it for one finished run: the
page shows the instruction, what the reasoner chose, the numbered part candidates
(``parts.png``) and one checkbox per candidate with its cue label. The person ticks the
right candidate(s), says whether they are to be grasped or kept free, writes why, and
submits; the correction is turned into an experience by
:func:`tograsp.corrections.correction_from_run` and stored at once. When several objects
stood on the table, the page also shows the numbered object candidates (``objects.png``)
with one radio button each: the person says which one the instruction meant ("this is the
hammer"), and :func:`tograsp.corrections.object_correction_from_run` stores that object-only
experience. Every text on the page is HTML-escaped.

What a correction must pass before it reaches the memory
---------------------------------------------------------
The experience store steers later grasps, so a page on another site must not be able to
write into it through the person's browser (cross-site request forgery) or by renaming
itself to the loopback address (DNS rebinding):

* the ``Host`` header of every request names a loopback name (``localhost``,
  ``127.0.0.1``, ``::1``) or the bound host (or one of ``allowed_hosts``), with the bound
  port; the ``Origin`` of a POST, when sent, is ``http://`` one of those names and port;
* a POST is ``application/x-www-form-urlencoded`` and carries the page's CSRF token
  (random per page, signed with a per-server secret, compared in constant time, valid for
  ``csrf_ttl_s``);
* every response forbids framing, sniffing and any resource but the page's own image
  (``Content-Security-Policy``, ``X-Frame-Options``, ``X-Content-Type-Options``).

A refusal is ``403`` and stores nothing. Only loopback is served unless
``allow_remote=True``; then an access token, part of :attr:`CorrectionServer.url`, is
required in every request's URL.

Limits
------
A fixed pool of ``max_workers`` threads handles the requests; connections are accepted at
once (the listen backlog, ``backlog``, never overflows into resets) and wait in a queue of
at most ``max_pending`` (beyond it: ``503``); reading a request (line, headers, body) must
finish within ``request_timeout_s`` or it is answered ``408`` / closed, so idle or slow
connections hold neither a thread nor a worker for long; a body over ``max_body_bytes``
is refused with ``413`` before it is read; a ``Content-Length`` that is not a
non-negative integer is ``400``, a missing one ``411``.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import html
import ipaddress
import logging
import queue
import re
import secrets
import socket
import sys
import threading
import time
import urllib.parse
from collections.abc import Callable, Iterable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from tograsp.core.errors import InputError, ToGraspError, describe
from tograsp.core.stage_results import ParseResult, PartsResult
from tograsp.memory.embedders import ImageEmbedder, TextEmbedder
from tograsp.memory.experience import Experience
from tograsp.memory.store import ExperienceStore
from tograsp.outputs import read_run

__all__ = ["CONTENT_SECURITY_POLICY", "CorrectionServer"]

logger = logging.getLogger(__name__)

_STYLE = """body{font-family:sans-serif;max-width:980px;margin:1.5em auto;color:#222}
img{max-width:100%;border:1px solid #ccc}label{display:block;margin:.2em 0}
.choice{background:#f4f4f4;padding:.6em;margin:.6em 0}textarea{width:100%;height:4em}
button{font-size:1.1em;padding:.3em 1.2em}"""

#: The page's Content-Security-Policy: its own image, its inline style, forms to itself, never framed.
CONTENT_SECURITY_POLICY = ("default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; form-action 'self'; "
                           "frame-ancestors 'none'")

_SECURITY_HEADERS = (
    ("Content-Security-Policy", CONTENT_SECURITY_POLICY),
    ("X-Frame-Options", "DENY"),
    ("X-Content-Type-Options", "nosniff"),
    # "same-origin", not "no-referrer": with "no-referrer" browsers send "Origin: null" on the form's POST
    ("Referrer-Policy", "same-origin"),
    ("Cache-Control", "no-store"),
)

#: Names that always mean this machine (the Host and Origin allow-list adds the bound host).
_LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})
_FORM_TYPE = "application/x-www-form-urlencoded"
_DIGITS = re.compile(r"[0-9]{1,18}")
_MAX_FORM_FIELDS = 200
_DRAIN_BYTES, _DRAIN_S = 256 * 1024, 1.0
#: Time to read a request that waited in the queue past its deadline (its data is usually there already).
_LATE_GRACE_S = 0.25
_BUSY_TEXT = "busy: too many requests; retry shortly\n"
_BUSY_ANSWER = ("HTTP/1.0 503 Service Unavailable\r\nContent-Type: text/plain; charset=utf-8\r\n"
                f"Content-Length: {len(_BUSY_TEXT)}\r\nRetry-After: 2\r\nConnection: close\r\n"
                + "".join(f"{name}: {value}\r\n" for name, value in _SECURITY_HEADERS) + "\r\n" + _BUSY_TEXT).encode()


def _is_loopback(host: str) -> bool:
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def _split_host(value: str) -> tuple[str, int] | None:
    """``(name, port)`` of a Host header (``name``, ``name:port``, ``[v6]:port``); None when malformed."""
    value = value.strip().lower()
    if value.startswith("["):
        name, bracket, rest = value[1:].partition("]")
        if not bracket or (rest and not rest.startswith(":")):
            return None
        port_text = rest[1:] if rest else ""
    else:
        if value.count(":") > 1:
            return None
        name, _, port_text = value.partition(":")
    if not name:
        return None
    if not port_text:
        return name, 80
    return (name, int(port_text)) if _DIGITS.fullmatch(port_text) else None


class _Watchdog:
    """Closes the reading side of connections whose request was not read in time (one thread for all)."""

    def __init__(self, period_s: float = 0.1) -> None:
        self._deadlines: dict[socket.socket, tuple[float, str]] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._period_s = period_s
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="tograsp-hitl-watchdog", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2)

    def arm(self, connection: socket.socket, deadline: float, peer: str) -> None:
        """Close the reading side of ``connection`` at ``deadline`` (``time.monotonic()``) unless disarmed."""
        with self._lock:
            self._deadlines[connection] = (deadline, peer)

    def disarm(self, connection: socket.socket) -> None:
        with self._lock:
            self._deadlines.pop(connection, None)

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            now = time.monotonic()
            with self._lock:
                late = [(c, peer) for c, (deadline, peer) in self._deadlines.items() if deadline <= now]
                for connection, _ in late:
                    del self._deadlines[connection]
            for connection, peer in late:
                logger.warning("request from %s was not read in time; closing it", peer)
                try:
                    connection.shutdown(socket.SHUT_RD)  # a blocked read returns end-of-file; writing still works
                except OSError:
                    pass


class _BoundedHTTPServer(HTTPServer):
    """An HTTP server with a fixed pool of ``max_workers`` threads and at most ``max_pending`` accepted connections.

    The accepting loop never waits for a worker, so the listen backlog does not overflow
    (an overflowing backlog resets connections); accepted connections wait in a queue,
    costing a file descriptor and no thread. Beyond ``max_pending`` a connection is
    answered ``503`` at once. Reading a request must end by ``request_timeout_s`` after
    it was accepted (or, when it waited longer than that in the queue, shortly after a
    worker took it: a client that already sent its request loses nothing).
    """

    def __init__(self, address: tuple[str, int], handler: type[BaseHTTPRequestHandler], app: CorrectionServer,
                 max_workers: int, max_pending: int, backlog: int) -> None:
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.request_queue_size = backlog
        self.app = app
        self._max_workers = max_workers
        self._pending: queue.Queue[tuple[Any, Any, float] | None] = queue.Queue(maxsize=max_pending)
        self._workers: list[threading.Thread] = []
        self._workers_lock = threading.Lock()
        super().__init__(address, handler)

    def start_workers(self) -> None:
        with self._workers_lock:
            if self._workers:
                return
            for k in range(self._max_workers):
                worker = threading.Thread(target=self._work, name=f"tograsp-hitl-worker-{k}", daemon=True)
                worker.start()
                self._workers.append(worker)

    def stop_workers(self) -> None:
        with self._workers_lock:
            while True:  # connections still waiting are closed unanswered
                try:
                    item = self._pending.get_nowait()
                except queue.Empty:
                    break
                if item is not None:
                    self.shutdown_request(item[0])
            for _ in self._workers:
                with contextlib.suppress(queue.Full):
                    self._pending.put(None, timeout=1)
            for worker in self._workers:
                worker.join(timeout=2)
            self._workers.clear()

    def server_activate(self) -> None:
        super().server_activate()
        self.socket.setblocking(False)  # the loop only accepts when the selector says a connection is there

    def process_request(self, request: Any, client_address: Any) -> None:
        """Queue an accepted connection, and every other one already waiting (the accepting loop never blocks)."""
        self._enqueue(request, client_address)
        while True:
            try:
                request, client_address = self.socket.accept()
            except OSError:  # BlockingIOError: none left
                return
            self._enqueue(request, client_address)

    def _enqueue(self, request: socket.socket, client_address: Any) -> None:
        request.setblocking(True)
        try:
            self._pending.put_nowait((request, client_address, time.monotonic()))
        except queue.Full:
            logger.warning("correction page overloaded: %d connections waiting; answering %s with 503",
                           self._pending.maxsize, client_address[0])
            with contextlib.suppress(OSError):
                request.setblocking(False)
                request.send(_BUSY_ANSWER)
            self.shutdown_request(request)

    def _work(self) -> None:
        while True:
            item = self._pending.get()
            if item is None:
                return
            request, client_address, accepted = item
            timeout = self.app.request_timeout_s
            deadline = max(accepted + timeout, time.monotonic() + min(timeout, _LATE_GRACE_S))
            self.app._watchdog.arm(request, deadline, str(client_address[0]))
            try:
                self.finish_request(request, client_address)
            except Exception:
                self.handle_error(request, client_address)
            finally:
                self.app._watchdog.disarm(request)
                self.shutdown_request(request)

    def handle_error(self, request: Any, client_address: Any) -> None:
        error = sys.exc_info()[1]
        if isinstance(error, (ConnectionError, TimeoutError)):
            logger.debug("connection from %s ended early: %r", client_address[0], error)
        else:
            logger.exception("error while serving %s", client_address[0])


class _Handler(BaseHTTPRequestHandler):
    """One request to the correction page (the checks are described in the module docstring)."""

    server_version = "tograsp-hitl"
    sys_version = ""
    _body_read = True  # False while a refused request's body is still unread (it is drained before closing)

    @property
    def app(self) -> CorrectionServer:
        return cast(_BoundedHTTPServer, self.server).app

    def setup(self) -> None:
        super().setup()
        # every single read and write; longer than the whole request's deadline, which the watchdog keeps
        self.connection.settimeout(self.app.request_timeout_s + 1.0)

    def end_headers(self) -> None:
        for name, value in _SECURITY_HEADERS:
            self.send_header(name, value)
        super().end_headers()

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (http.server's signature)
        logger.debug("%s %s", self.address_string(), format % args)

    # -- answers
    def _send(self, status: HTTPStatus, body: bytes, kind: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        if not self._body_read:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(body)

    def _refuse(self, status: HTTPStatus, title: str, text: str) -> None:
        level = logging.INFO if status == HTTPStatus.NOT_FOUND else logging.WARNING
        logger.log(level, "refused %s %s from %s: %d %s", self.command, self.path[:80], self.address_string(),
                   status.value, text)
        page = self.app.message_page(title, text, "error", back=self.app.access_token is None)
        self._send(status, page.encode(), "text/html; charset=utf-8")
        if not self._body_read:
            self._drain()

    def _drain(self) -> None:
        """Read (and drop) what the client still sends, briefly, so that closing does not reset the connection.

        Closing a socket with unread input makes the kernel answer with a reset, which can
        destroy the response before the client reads it.
        """
        try:
            self.wfile.flush()
            self.connection.shutdown(socket.SHUT_WR)
            deadline, left = time.monotonic() + _DRAIN_S, _DRAIN_BYTES
            while left > 0:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self.connection.settimeout(remaining)
                chunk = self.connection.recv(min(65536, left))
                if not chunk:
                    break
                left -= len(chunk)
        except OSError:
            pass

    # -- requests
    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        self.app._watchdog.disarm(self.connection)
        url = urllib.parse.urlsplit(self.path)
        refusal = self.app._refusal(self.headers.get("Host"), None, url.query, post=False)
        if refusal is not None:
            self._refuse(HTTPStatus.FORBIDDEN, "Refused", refusal)
            return
        if url.path == "/":
            self._send(HTTPStatus.OK, self.app.page().encode(), "text/html; charset=utf-8")
        elif url.path in ("/parts.png", "/objects.png") and (self.app.run_dir / url.path[1:]).is_file():
            self._send(HTTPStatus.OK, (self.app.run_dir / url.path[1:]).read_bytes(), "image/png")
        else:
            self._refuse(HTTPStatus.NOT_FOUND, "Not found", url.path)

    def do_POST(self) -> None:  # noqa: N802
        self._body_read = False
        url = urllib.parse.urlsplit(self.path)
        refusal = self.app._refusal(self.headers.get("Host"), self.headers.get("Origin"), url.query, post=True)
        if refusal is not None:
            self._refuse(HTTPStatus.FORBIDDEN, "Refused", refusal)
            return
        if url.path != "/correct":
            self._refuse(HTTPStatus.NOT_FOUND, "Not found", url.path)
            return
        if self.headers.get_content_type() != _FORM_TYPE:
            self._refuse(HTTPStatus.FORBIDDEN, "Refused", describe(
                "Content-Type", _FORM_TYPE, self.headers.get("Content-Type", "none"),
                "Submit the form on the correction page."))
            return
        length = self._content_length()
        if length is None:
            return
        try:
            body = self.rfile.read(length)
        except TimeoutError:
            body = b""
        if len(body) < length:
            self._refuse(HTTPStatus.REQUEST_TIMEOUT, "Timed out", describe(
                "request body", f"{length} bytes within {self.app.request_timeout_s:g} s", f"{len(body)} bytes"))
            return
        self._body_read = True
        self.app._watchdog.disarm(self.connection)
        try:
            form = urllib.parse.parse_qs(body.decode("utf-8"), max_num_fields=_MAX_FORM_FIELDS)
        except (UnicodeDecodeError, ValueError) as exc:
            self._refuse(HTTPStatus.BAD_REQUEST, "Not stored", describe(
                "form", f"UTF-8 form fields (at most {_MAX_FORM_FIELDS})", f"an unreadable body ({exc})"))
            return
        if not self.app._csrf_ok((form.get("csrf") or [""])[0]):
            self._refuse(HTTPStatus.FORBIDDEN, "Refused", describe(
                "csrf", "the token of a page this server gave out", "a missing, expired or wrong token",
                "Reload the correction page and submit it again."))
            return
        try:
            status, page = self.app.submit(form)
        except Exception:  # a bug below: answer, and keep the traceback in the log
            logger.exception("correction from %s failed", self.address_string())
            status, page = HTTPStatus.INTERNAL_SERVER_ERROR, self.app.message_page(
                "Not stored", "The server failed to store the correction; its log has the details.", "error")
        self._send(status, page.encode(), "text/html; charset=utf-8")

    def _content_length(self) -> int | None:
        """The declared body length, or None after refusing the request (400, 411 or 413)."""
        if self.headers.get("Transfer-Encoding") is not None:
            self._refuse(HTTPStatus.BAD_REQUEST, "Not stored", describe(
                "Transfer-Encoding", "none (the form is sent with a Content-Length)",
                self.headers.get("Transfer-Encoding")))
            return None
        values = self.headers.get_all("Content-Length") or []
        if not values:
            self._refuse(HTTPStatus.LENGTH_REQUIRED, "Not stored",
                         describe("Content-Length", "the body's length in bytes", "no header"))
            return None
        if len({v.strip() for v in values}) != 1 or not _DIGITS.fullmatch(values[0].strip()):
            self._refuse(HTTPStatus.BAD_REQUEST, "Not stored", describe(
                "Content-Length", "one non-negative integer", ", ".join(repr(v) for v in values)))
            return None
        length = int(values[0])
        if length > self.app.max_body_bytes:
            self._refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, "Too large", describe(
                "request body", f"at most {self.app.max_body_bytes} bytes", f"{length} bytes"))
            return None
        return length


class CorrectionServer:
    """The correction page for one run (a resource: use it as a context manager).

    Parameters
    ----------
    run_dir : str or Path
        A folder written by ``tograsp demo`` or ``tograsp select`` (``decisions.jsonl``, ``parts.png``).
    db_path : str or Path
        The experience store (opened once at start to check it, then per request, in the
        thread that serves it).
    text_embedder, image_embedder
        The embedders the store is searched with.
    scene_path : str or Path, optional
        The run's scene (default ``run_dir/scene.npz``).
    host : str
        Interface to listen on (default loopback only; any other needs ``allow_remote``).
    port : int
        0 picks a free port.
    allow_remote : bool
        Allow a ``host`` that is not loopback (e.g. ``0.0.0.0``). Every request must then
        carry :attr:`access_token` in its URL (:attr:`url` includes it).
    allowed_hosts : iterable of str
        More names that requests may use in ``Host`` and ``Origin`` (the machine's name
        on the network, for instance); the loopback names and the bound host always count.
    max_body_bytes : int
        Largest form accepted (larger: 413, unread).
    request_timeout_s : float
        Time to send a whole request (line, headers, body); also the limit of every read and write.
    max_workers : int
        Requests handled at once (threads of the pool).
    max_pending : int
        Accepted connections waiting for a worker (more: 503).
    backlog : int
        Connections the kernel holds before they are accepted (accepting never waits).
    csrf_ttl_s : float
        How long a page's CSRF token stays valid.

    Raises
    ------
    FileFormatError
        If the run has no decision record, or the store is not a tograsp store.
    InputError
        If ``host`` is not loopback and ``allow_remote`` is not set, a limit is not positive,
        or the store cannot be opened for writing.
    """

    def __init__(self, run_dir: str | Path, db_path: str | Path, text_embedder: TextEmbedder,
                 image_embedder: ImageEmbedder, scene_path: str | Path | None = None, host: str = "127.0.0.1",
                 port: int = 0, *, allow_remote: bool = False, allowed_hosts: Iterable[str] = (),
                 max_body_bytes: int = 64 * 1024, request_timeout_s: float = 10.0, max_workers: int = 16,
                 max_pending: int = 512, backlog: int = 128, csrf_ttl_s: float = 12 * 3600.0) -> None:
        for name, value in (("max_body_bytes", max_body_bytes), ("request_timeout_s", request_timeout_s),
                            ("max_workers", max_workers), ("max_pending", max_pending), ("backlog", backlog),
                            ("csrf_ttl_s", csrf_ttl_s)):
            if not (isinstance(value, (int, float)) and value > 0):
                raise InputError(describe(name, "a number > 0", repr(value)))
        if not _is_loopback(host) and not allow_remote:
            raise InputError(describe(
                "host", "a loopback address (127.0.0.1, ::1 or localhost)", repr(host),
                "The correction page writes into the memory; to serve other machines pass allow_remote=True "
                "(tograsp memory serve --allow-remote) and give them the URL with its access token."))
        self.run_dir = Path(run_dir)
        run = read_run(self.run_dir)
        self.record = run.record
        #: The run's object candidate IDs (empty: one object, or a run that did not keep them).
        self.object_ids: tuple[int, ...] = tuple(int(i) for i in run.objects.ids) if run.objects is not None else ()
        self.db_path, self.scene_path = Path(db_path), scene_path
        ExperienceStore(self.db_path).close()  # a folder, a read-only file or a foreign file fails here, not later
        self.text_embedder, self.image_embedder = text_embedder, image_embedder
        self.max_body_bytes, self.request_timeout_s = int(max_body_bytes), float(request_timeout_s)
        self.csrf_ttl_s = float(csrf_ttl_s)
        self.allow_remote = bool(allow_remote)
        #: Required in every URL when serving remotely (None on loopback).
        self.access_token: str | None = secrets.token_urlsafe(24) if allow_remote else None
        self._secret = secrets.token_bytes(32)
        self._lock = threading.Lock()
        self._watchdog = _Watchdog()
        self._httpd = _BoundedHTTPServer((host.strip("[]"), port), _Handler, self, int(max_workers),
                                         int(max_pending), int(backlog))
        self._thread: threading.Thread | None = None
        bound = self._bound_host()
        names = set(_LOOPBACK_NAMES) | {bound.lower()} | {h.strip().strip("[]").lower() for h in allowed_hosts}
        if bound in ("0.0.0.0", "::"):  # every interface: the machine's names and addresses
            names |= {socket.gethostname().lower(), socket.getfqdn().lower()}
            try:
                names |= {str(info[4][0]).lower() for info in socket.getaddrinfo(socket.gethostname(), None)}
            except OSError:
                logger.debug("the addresses of %s are unknown; pass allowed_hosts", socket.gethostname())
        self._names = frozenset(n for n in names if n)
        if allow_remote and not _is_loopback(bound):
            logger.warning("correction page serves %s, not only loopback; every request needs the access token",
                           bound)

    # -- resource handling
    def _bound_host(self) -> str:
        host = self._httpd.server_address[0]
        return host.decode() if isinstance(host, bytes) else str(host)

    @property
    def port(self) -> int:
        """The port listened on."""
        return int(self._httpd.server_address[1])

    @property
    def url(self) -> str:
        """The page's address (with the access token when serving remotely)."""
        name = self._bound_host()
        if name in ("0.0.0.0", "::"):
            name = socket.gethostname()
        if ":" in name:
            name = f"[{name}]"
        return f"http://{name}:{self.port}" + self._link("/")

    def start(self) -> CorrectionServer:
        """Serve in a background thread."""
        self._watchdog.start()
        self._httpd.start_workers()
        self._thread = threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="tograsp-hitl", daemon=True)
        self._thread.start()
        logger.info("correction page at %s", self.url)
        return self

    def serve_forever(self) -> None:
        """Serve in this thread until interrupted."""
        self._watchdog.start()
        self._httpd.start_workers()
        self._httpd.serve_forever()

    def close(self) -> None:
        """Stop serving and release the port (connections still waiting are closed)."""
        if self._thread is not None:
            self._httpd.shutdown()
            self._thread.join(timeout=5)
        self._httpd.stop_workers()
        self._watchdog.stop()
        self._httpd.server_close()

    def __enter__(self) -> CorrectionServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- request checks
    def _link(self, path: str) -> str:
        return path if self.access_token is None else f"{path}?token={self.access_token}"

    def _name_ok(self, name: str | None, port: int | None) -> bool:
        return name is not None and name.lower() in self._names and port == self.port

    def _refusal(self, host: str | None, origin: str | None, query: str, post: bool) -> str | None:
        """Why a request is refused (Host, Origin, access token), or None when it may go on."""
        split = _split_host(host) if host else None
        if split is None or not self._name_ok(*split):
            return describe("Host", f"this server ({', '.join(sorted(self._names))} on port {self.port})",
                            repr(host), "Open the page by the address the server printed.")
        if self.access_token is not None:
            given = (urllib.parse.parse_qs(query).get("token") or [""])[0]
            if not hmac.compare_digest(given.encode(), self.access_token.encode()):
                return describe("token", "the access token printed when the server started", "another or none",
                                "Open the page by the full address the server printed.")
        if post and origin is not None:
            try:
                parts = urllib.parse.urlsplit(origin)
                port = parts.port or 80
            except ValueError:
                parts, port = None, 0
            if parts is None or parts.scheme != "http" or parts.path or parts.username is not None \
                    or not self._name_ok(parts.hostname, port):
                return describe("Origin", f"http://{{{', '.join(sorted(self._names))}}}:{self.port}", repr(origin),
                                "Corrections are accepted only from the correction page itself.")
        return None

    def _new_csrf(self) -> str:
        issued = str(int(time.time()))
        nonce = secrets.token_urlsafe(18)
        mac = hmac.new(self._secret, f"{issued}.{nonce}".encode(), hashlib.sha256).hexdigest()
        return f"{issued}.{nonce}.{mac}"

    def _csrf_ok(self, token: str) -> bool:
        issued, _, rest = token.partition(".")
        nonce, _, mac = rest.partition(".")
        if not (_DIGITS.fullmatch(issued) and nonce and mac):
            return False
        expected = hmac.new(self._secret, f"{issued}.{nonce}".encode(), hashlib.sha256).hexdigest()
        if not hmac.compare_digest(expected.encode(), mac.encode("utf-8", "replace")):
            return False
        age = time.time() - int(issued)
        return -60.0 <= age <= self.csrf_ttl_s

    # -- pages
    def _parts(self) -> PartsResult:
        return self.record.result("parts") if self.record.has_stage("parts") else PartsResult()

    def page(self) -> str:
        """The correction form (with a fresh CSRF token)."""
        esc = html.escape
        parse: ParseResult | None = self.record.result("parse") if self.record.has_stage("parse") else None
        task = parse.task if parse is not None else None
        parts = self._parts()
        chosen = parts.selection
        rows = [f'<label><input type="checkbox" name="part" value="{c.id}" id="part-{c.id}"> '
                f'<b>{c.id}</b>: {esc(c.label)}</label>' for c in parts.candidates]
        task_line = "not parsed"
        if task is not None:
            task_line = (f"{esc(task.action)} the {esc(task.target_object)}; grasp "
                         f"{esc(', '.join(task.grasp_parts))}; keep free "
                         f"{esc(', '.join(task.avoid_parts) or 'nothing')}")
        region_ids = list(chosen.region_ids) if chosen is not None else []
        body = [f"<h1>Correct the run</h1><p id='instruction'><b>Instruction:</b> "
                f"{esc(self.record.instruction)}</p><p><b>Task:</b> {task_line}</p>",
                f"<p id='reasoner'><b>The reasoner chose:</b> parts {esc(str(region_ids))} "
                f"({esc(chosen.source if chosen is not None else 'none')}): "
                f"{esc(chosen.reasoning if chosen is not None else '')}</p>",
                f'<img id="parts" src="{esc(self._link("/parts.png"))}" alt="numbered part candidates">']
        if not rows:
            body.append("<p id='error'>This run has no part candidates to correct.</p>")
        else:
            body.append(f'<form method="post" action="{esc(self._link("/correct"))}">'
                        f'<input type="hidden" name="csrf" value="{esc(self._new_csrf())}">'
                        '<div class="choice"><b>The right part(s):</b>'
                        + "".join(rows) + '</div><div class="choice"><b>These parts are</b> '
                        '<label><input type="radio" name="role" value="grasp" id="role-grasp" checked> where to '
                        'grasp</label><label><input type="radio" name="role" value="avoid" id="role-avoid"> to keep '
                        'free</label></div><p><b>Why:</b></p><textarea name="reason" id="reason"></textarea>'
                        '<p><button type="submit" id="submit">Store the correction</button></p></form>')
        if len(self.object_ids) > 1 and (self.run_dir / "objects.png").is_file():
            # in clutter the object comes first: the parts below were read on the object the run took
            body.insert(1, self._object_form(task.target_object if task is not None else "")
                        + "<h2>Correct the part choice</h2>")
        return self._html("tograsp: correct the part choice", "".join(body))

    def _object_form(self, target: str) -> str:
        """The form that says which object candidate the instruction meant."""
        esc = html.escape
        objects = self.record.result("objects") if self.record.has_stage("objects") else None
        chosen = getattr(objects, "target_id", None)
        rows = "".join(f'<label><input type="radio" name="object" value="{i}" id="object-{i}"> <b>{i}</b></label>'
                       for i in self.object_ids)
        return (f"<h2>Correct the object choice</h2><p id='object-reasoner'><b>The target the run took:</b> "
                f"{esc(str(chosen) if chosen is not None else 'none')}</p>"
                f'<img id="objects" src="{esc(self._link("/objects.png"))}" alt="numbered object candidates">'
                f'<form method="post" action="{esc(self._link("/correct"))}">'
                f'<input type="hidden" name="csrf" value="{esc(self._new_csrf())}">'
                f'<div class="choice"><b>The object the instruction means:</b>{rows}</div>'
                f'<p><b>It is a</b> <input type="text" name="name" id="name" value="{esc(target)}"></p>'
                '<p><b>Why:</b></p><textarea name="reason" id="object-reason"></textarea>'
                '<p><button type="submit" id="submit-object">Store the object</button></p></form>')

    def message_page(self, title: str, text: str, element_id: str, back: bool = True) -> str:
        """A page with one message (and, with ``back``, a link to the form, holding the access token if any).

        Pages answering a refused request are made with ``back=False``: they must not hand
        out the access token.
        """
        link = f"<p><a href='{html.escape(self._link('/'))}'>back</a></p>" if back else ""
        return self._html(title, f"<h1>{html.escape(title)}</h1><p id='{element_id}'>{html.escape(text)}</p>{link}")

    @staticmethod
    def _html(title: str, body: str) -> str:
        return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
                f"<style>{_STYLE}</style></head><body>{body}</body></html>")

    def submit(self, form: dict[str, list[str]]) -> tuple[HTTPStatus, str]:
        """Store the correction in ``form`` (fields ``part``, ``role``, ``reason``); returns (status, page).

        A form with an ``object`` field (and ``name``, ``reason``) stores an object-only correction.
        The request checks (Host, Origin, CSRF token) are the handler's; this only validates the fields.
        """
        if "object" in form:
            return self._store_answer(lambda: self._object_correction(form), "object correction",
                                      lambda e: f"object {form['object'][0]} is the '{e.target_object}'")
        return self._store_answer(lambda: self._part_correction(form), "correction",
                                  lambda e: f"{e.part_role} the '{e.part_cue}'")

    def _store_answer(self, build: Callable[[], tuple[Experience, NDArray[np.uint8]]], kind: str,
                      said: Callable[[Experience], str]) -> tuple[HTTPStatus, str]:
        """Build the experience (a refusal is answered 400 with its reason), store it, answer with what it says."""
        try:
            experience, crop = build()
            with self._lock, ExperienceStore(self.db_path) as store:
                store.add(experience, crop)
        except ToGraspError as exc:
            logger.warning("%s refused: %s", kind, exc)
            return HTTPStatus.BAD_REQUEST, self.message_page("Not stored", str(exc), "error")
        text = f"Stored experience {experience.experience_id}: {said(experience)} for '{experience.instruction}'."
        return HTTPStatus.OK, self.message_page("Stored", text, "stored")

    def _part_correction(self, form: dict[str, list[str]]) -> tuple[Experience, NDArray[np.uint8]]:
        from tograsp.corrections import correction_from_run

        try:
            ids = [int(v) for v in form.get("part", [])]
        except ValueError as exc:
            raise InputError(describe("part", "candidate numbers", form.get("part"))) from exc
        if not ids:
            raise InputError(describe("part", "at least one ticked candidate", "none",
                                      "Tick the candidate(s) the task should use."))
        role = (form.get("role") or ["grasp"])[0]
        if role not in ("grasp", "avoid"):
            raise InputError(describe("role", "'grasp' or 'avoid'", repr(role)))
        return correction_from_run(self.run_dir, ids, _reason(form), self.text_embedder, self.image_embedder,
                                   role, self.scene_path)  # type: ignore[arg-type]

    def _object_correction(self, form: dict[str, list[str]]) -> tuple[Experience, NDArray[np.uint8]]:
        from tograsp.corrections import object_correction_from_run

        values = form.get("object", [])
        if len(values) != 1 or not values[0].strip().isdigit():
            raise InputError(describe("object", "one object candidate number", values,
                                      "Choose the object the instruction means."))
        name = (form.get("name") or [""])[0].strip()
        if not name:
            raise InputError(describe("name", "what the object is (e.g. hammer)", "nothing"))
        return object_correction_from_run(self.run_dir, int(values[0]), _reason(form), self.text_embedder,
                                          self.image_embedder, name, self.scene_path)

def _reason(form: dict[str, list[str]]) -> str:
    """The form's ``reason``, which a correction must give."""
    reason = (form.get("reason") or [""])[0].strip()
    if not reason:
        raise InputError(describe("reason", "a few words on why", "nothing",
                                  "Say why, so that the next person can judge the experience."))
    return reason
