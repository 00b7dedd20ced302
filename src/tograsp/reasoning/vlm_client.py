"""The OpenAI-compatible chat client of the reasoning stages (OpenAI, vLLM, Ollama, LM Studio ...).

One protocol, :class:`ChatClient`, with two implementations:

* :class:`OpenAICompatibleClient` POSTs ``{base_url}/chat/completions``, asks for
  structured output through ``response_format`` (a strict JSON schema, plain JSON mode,
  or nothing for servers without either), retries transient failures with exponential
  backoff (or the server's ``Retry-After``) within a deadline and raises a typed error
  that says what went wrong and how to fix it.
* :class:`ReplayClient` answers with recorded replies in order, so a recorded decision
  can be re-run offline and tests need no server.

Messages use the OpenAI chat format; :func:`text_part` and :func:`image_part` build the
content parts of a multimodal user message::

    messages = [
        {"role": "system", "content": "You rank grasp candidates ..."},
        {"role": "user", "content": [text_part("Task: pour from the mug"), image_part(overlay_rgb)]},
    ]
    reply = OpenAICompatibleClient(VLMConfig.from_env()).chat(messages, schema=critic_json_schema(ids))

Transport
---------
The client speaks HTTP/1.1 through the standard library's :mod:`http.client`, one
connection per attempt. That adds no dependency (httpx is not among tograsp's
requirements, and its timeouts, like urllib's, bound each socket operation rather than
the whole exchange, so an overall deadline needs the same chunked reads either way), and
it gives the control the client needs, which ``urllib.request`` hides behind handlers:

* **No redirects.** A 3xx answer is an error that names its ``Location``; it is never
  followed, so the ``Authorization`` header cannot travel to another host.
* **https for remote hosts.** ``http://`` is accepted only for loopback hosts
  (127.0.0.0/8, ``::1``, ``localhost``) unless ``VLMConfig.allow_insecure_http`` is set;
  certificates are verified with :func:`ssl.create_default_context`.
* **Deadlines.** Each call has an overall deadline (``VLMConfig.deadline_s``) that bounds
  connecting, sending and every read of the reply, retries and their waits included: every
  socket operation gets the time left as its timeout, and the clock is checked between
  reads, so a server that stalls or drips its reply byte by byte cannot hold a call
  longer. ``timeout_s`` bounds one attempt the same way. A decision of the pipeline
  shares a further budget (``VLMConfig.decision_deadline_s``) across all its calls,
  started by :meth:`OpenAICompatibleClient.new_decision` (or :func:`start_decision`).
  Running out raises :class:`DeadlineExceededError`, a
  :class:`~tograsp.core.errors.BackendUnavailableError`, which the reasoning stages turn
  into their recorded fallback.
* **Size.** A reply is read up to ``VLMConfig.max_reply_bytes``; a longer one is cut and
  raises :class:`ReplyTooLargeError` (a :class:`~tograsp.core.errors.ModelReplyError`)
  carrying a short, marked excerpt and the SHA-256 of the bytes read, for the record.

Proxies follow the usual ``http_proxy`` / ``https_proxy`` / ``no_proxy`` variables (http://
proxies; https endpoints are tunnelled with ``CONNECT``), read when the client is made;
loopback endpoints never go through a proxy.

The API key is a secret: it is kept out of ``repr``, log records, error messages and
records (:func:`tograsp.core.serialization.to_jsonable` skips the field), and it is
redacted from any server error body quoted in an error.
"""

from __future__ import annotations

import base64
import email.utils
import hashlib
import http.client
import io
import ipaddress
import json
import logging
import math
import os
import re
import socket
import ssl
import time
import urllib.parse
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC
from typing import Any, Protocol, cast, runtime_checkable

import numpy as np

from tograsp.core.errors import (
    BackendUnavailableError,
    ConfigError,
    InputError,
    ModelReplyError,
    describe,
)

__all__ = [
    "VLM_ENV",
    "VLM_INSECURE_HTTP_ENV",
    "OPENAI_BASE_URL",
    "RESPONSE_FORMATS",
    "VLMConfig",
    "ChatReply",
    "ChatClient",
    "DecisionBudget",
    "DeadlineExceededError",
    "ReplyTooLargeError",
    "OpenAICompatibleClient",
    "ReplayClient",
    "is_loopback_host",
    "start_decision",
    "image_part",
    "text_part",
]

logger = logging.getLogger(__name__)

#: Environment variables that configure the VLM endpoint, tograsp's first, then OpenAI's.
VLM_ENV: dict[str, tuple[str, ...]] = {
    "base_url": ("TOGRASP_VLM_BASE_URL", "OPENAI_BASE_URL"),
    "model": ("TOGRASP_VLM_MODEL",),
    "api_key": ("TOGRASP_VLM_API_KEY", "OPENAI_API_KEY"),
}

#: Set to 1 / true / yes / on to allow ``http://`` to a host that is not loopback (``VLMConfig.allow_insecure_http``).
VLM_INSECURE_HTTP_ENV = "TOGRASP_VLM_ALLOW_INSECURE_HTTP"

#: The endpoint used when a key is set and no base URL.
OPENAI_BASE_URL = "https://api.openai.com/v1"

#: How the structured output is requested: a strict JSON schema, JSON mode, or not at all.
RESPONSE_FORMATS = ("json_schema", "json_object", "none")

#: HTTP statuses worth another attempt (timeouts, conflicts, rate limits); every 5xx is too.
_RETRY_STATUSES = frozenset({408, 409, 429})
_SCHEMA_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_EXCERPT_CHARS = 150
_REDACTED = "<redacted>"
_CHUNK_BYTES = 64 * 1024  # one read of the reply body; the clock is checked between reads
_ERROR_BODY_BYTES = 64 * 1024  # what is read of a non-2xx body (only an excerpt is quoted)
_KEPT_BYTES = 64 * 1024  # what the record keeps of a reply over max_reply_bytes
_MIN_REPLY_BYTES = 1024
_TRUE = frozenset({"1", "true", "yes", "on"})
_FALSE = frozenset({"", "0", "false", "no", "off"})


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def is_loopback_host(host: str) -> bool:
    """Whether ``host`` (a URL's host name, brackets allowed) is ``localhost``, in 127.0.0.0/8 or ``::1``.

    Names other than ``localhost`` are not resolved: ``http://my-box.local`` is not loopback.
    """
    name = host.strip().strip("[]").rstrip(".").lower()
    if name == "localhost":
        return True
    try:
        address = ipaddress.ip_address(name.split("%", 1)[0])
    except ValueError:
        return False
    if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
        return address.ipv4_mapped.is_loopback
    return address.is_loopback


@dataclass(frozen=True)
class VLMConfig:
    """Settings of an OpenAI-compatible chat endpoint.

    Attributes
    ----------
    base_url : str
        The API root, up to and including the version, e.g. ``https://api.openai.com/v1``,
        ``http://localhost:8000/v1`` (vLLM), ``http://localhost:11434/v1`` (Ollama),
        ``http://localhost:1234/v1`` (LM Studio). ``/chat/completions`` is appended.
        Must be ``https://`` unless the host is loopback or ``allow_insecure_http`` is set.
    model : str
        The model name the server knows, e.g. ``gpt-4o`` or ``Qwen/Qwen2.5-VL-7B-Instruct``.
    api_key : str or None
        Sent as ``Authorization: Bearer <key>`` when set; local servers usually need none.
        Never shown in ``repr``, logs, errors or records, and never sent anywhere but the
        endpoint (redirects are not followed).
    timeout_s : float
        The most one attempt may take, connecting, sending and the whole reply included
        (> 0). An attempt that runs out is retried while the deadlines leave time. By
        default it equals ``deadline_s``, so one slow attempt may use the whole deadline;
        set it lower to retry a stalled attempt sooner.
    max_retries : int
        Further attempts after a connection error, a timed-out attempt or HTTP 408/409/429/5xx (>= 0).
    retry_backoff_s : float
        Sleep before retry ``k`` (0-based) is ``retry_backoff_s * 2**k`` seconds (>= 0),
        unless the server's ``Retry-After`` says otherwise. A wait that would not end
        before a deadline is not started: the call gives up at once, saying why.
    temperature : float
        Sampling temperature in [0, 2]; 0 makes decisions as repeatable as the server allows.
    max_tokens : int
        Upper bound on the reply's length in tokens (>= 1).
    response_format : str
        How a schema is requested: ``"json_schema"`` (strict structured output),
        ``"json_object"`` (JSON mode; the schema is then only in the prompt) or
        ``"none"`` (servers that support neither).
    deadline_s : float
        Overall deadline of one :meth:`~OpenAICompatibleClient.chat` call in seconds (> 0):
        connecting, sending, every read of the reply, every retry and every wait before a
        retry. Running out raises :class:`DeadlineExceededError`.
    decision_deadline_s : float or None
        The budget in seconds (> 0) shared by every call of one pipeline decision, from
        :meth:`~OpenAICompatibleClient.new_decision` on; a call made after it ran out
        fails at once with :class:`DeadlineExceededError`. None: no decision budget.
    max_reply_bytes : int
        The most bytes of a 2xx reply body that are read (>= 1024; default 1 MiB). A longer
        reply is cut and unusable (:class:`ReplyTooLargeError`).
    allow_insecure_http : bool
        Allow ``http://`` to a host that is not loopback (a LAN server you trust). The key,
        the prompts and the images then cross the network unencrypted.
    """

    base_url: str
    model: str
    api_key: str | None = field(default=None, repr=False, metadata={"secret": True})
    timeout_s: float = 30.0
    max_retries: int = 2
    retry_backoff_s: float = 1.0
    temperature: float = 0.0
    max_tokens: int = 1024
    response_format: str = "json_schema"
    deadline_s: float = 30.0
    decision_deadline_s: float | None = 30.0
    max_reply_bytes: int = 1 << 20
    allow_insecure_http: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.base_url, str) or not self.base_url.strip():
            raise ConfigError(describe("VLMConfig.base_url", "a non-empty URL string", repr(self.base_url),
                                       f"Set {VLM_ENV['base_url'][0]}, e.g. http://localhost:8000/v1."))
        parsed = urllib.parse.urlsplit(self.base_url)
        try:
            _ = parsed.port  # raises ValueError for a port that is not a number in 0-65535
        except ValueError:
            parsed = parsed._replace(netloc="")
        if parsed.scheme not in ("http", "https") or not parsed.hostname:
            raise ConfigError(describe("VLMConfig.base_url", "an http:// or https:// URL with a host",
                                       repr(self.base_url), "Write the full API root, e.g. http://localhost:8000/v1."))
        if not isinstance(self.allow_insecure_http, bool):
            raise ConfigError(describe("VLMConfig.allow_insecure_http", "True or False",
                                       repr(self.allow_insecure_http)))
        if parsed.scheme == "http" and not is_loopback_host(parsed.hostname) and not self.allow_insecure_http:
            raise ConfigError(describe(
                "VLMConfig.base_url", "https:// for a host that is not loopback (127.0.0.0/8, ::1, localhost)",
                repr(self.base_url),
                "Use the server's https:// address or an SSH tunnel to localhost; on a network you trust, set "
                f"allow_insecure_http=True ({VLM_INSECURE_HTTP_ENV}=1) to send the key, prompts and images "
                "unencrypted."))
        if not isinstance(self.model, str) or not self.model.strip():
            raise ConfigError(describe("VLMConfig.model", "a non-empty model name", repr(self.model),
                                       f"Set {VLM_ENV['model'][0]} to a model the server serves."))
        if self.api_key is not None and (not isinstance(self.api_key, str) or not self.api_key):
            # Never echo the value: it may be a real key of the wrong type.
            raise ConfigError(describe("VLMConfig.api_key", "a non-empty string or None",
                                       f"a value of type {type(self.api_key).__name__}"
                                       + (" (empty)" if self.api_key == "" else ""),
                                       "Leave the key unset for servers that need none."))
        if not _is_number(self.timeout_s) or self.timeout_s <= 0:
            raise ConfigError(describe("VLMConfig.timeout_s", "a finite number of seconds > 0", repr(self.timeout_s)))
        if isinstance(self.max_retries, bool) or not isinstance(self.max_retries, int) or self.max_retries < 0:
            raise ConfigError(describe("VLMConfig.max_retries", "an integer >= 0", repr(self.max_retries)))
        if not _is_number(self.retry_backoff_s) or self.retry_backoff_s < 0:
            raise ConfigError(describe("VLMConfig.retry_backoff_s", "a finite number of seconds >= 0",
                                       repr(self.retry_backoff_s)))
        if not _is_number(self.temperature) or not 0.0 <= self.temperature <= 2.0:
            raise ConfigError(describe("VLMConfig.temperature", "a number in [0, 2]", repr(self.temperature)))
        if isinstance(self.max_tokens, bool) or not isinstance(self.max_tokens, int) or self.max_tokens < 1:
            raise ConfigError(describe("VLMConfig.max_tokens", "an integer >= 1", repr(self.max_tokens)))
        if self.response_format not in RESPONSE_FORMATS:
            raise ConfigError(describe("VLMConfig.response_format", f"one of {list(RESPONSE_FORMATS)}",
                                       repr(self.response_format),
                                       "Use 'json_object' or 'none' for servers without structured outputs."))
        if not _is_number(self.deadline_s) or self.deadline_s <= 0:
            raise ConfigError(describe("VLMConfig.deadline_s", "a finite number of seconds > 0",
                                       repr(self.deadline_s)))
        if self.decision_deadline_s is not None and (
                not _is_number(self.decision_deadline_s) or self.decision_deadline_s <= 0):
            raise ConfigError(describe("VLMConfig.decision_deadline_s", "a finite number of seconds > 0, or None",
                                       repr(self.decision_deadline_s)))
        if (isinstance(self.max_reply_bytes, bool) or not isinstance(self.max_reply_bytes, int)
                or self.max_reply_bytes < _MIN_REPLY_BYTES):
            raise ConfigError(describe("VLMConfig.max_reply_bytes", f"an integer >= {_MIN_REPLY_BYTES}",
                                       repr(self.max_reply_bytes)))

    @property
    def endpoint(self) -> str:
        """The chat-completions URL: ``{base_url without trailing /}/chat/completions``."""
        return f"{self.base_url.rstrip('/')}/chat/completions"

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None, **overrides: Any) -> VLMConfig:
        """Read the endpoint from the environment variables in :data:`VLM_ENV`.

        For each setting tograsp's variable wins over OpenAI's; empty values count as unset.
        With a key but no base URL the endpoint is OpenAI's (:data:`OPENAI_BASE_URL`), as
        the OpenAI client does; without a key a base URL is required (a local server).
        :data:`VLM_INSECURE_HTTP_ENV` sets ``allow_insecure_http`` unless it is overridden.

        Parameters
        ----------
        environ : Mapping, optional
            The environment to read (default ``os.environ``).
        **overrides
            Further fields (``timeout_s``, ``response_format`` ...) passed to the constructor.

        Returns
        -------
        VLMConfig

        Raises
        ------
        ConfigError
            When the model, or both the base URL and the key, are missing (the message names every missing
            variable and how to set it), or a value is invalid.
        """
        env = os.environ if environ is None else environ
        values: dict[str, str | None] = {}
        for setting, names in VLM_ENV.items():
            values[setting] = next((env[name] for name in names if env.get(name)), None)
        if values["base_url"] is None and values["api_key"] is not None:
            values["base_url"] = OPENAI_BASE_URL
        missing = [setting for setting in ("base_url", "model") if values[setting] is None]
        if missing:
            unset = [name for setting in missing for name in VLM_ENV[setting]]
            raise ConfigError(describe(
                "VLM endpoint", "a base URL (TOGRASP_VLM_BASE_URL or OPENAI_BASE_URL) and a model "
                "(TOGRASP_VLM_MODEL) in the environment", "unset: " + ", ".join(unset),
                "Export them, e.g. TOGRASP_VLM_BASE_URL=http://localhost:8000/v1 "
                "TOGRASP_VLM_MODEL=Qwen/Qwen2.5-VL-7B-Instruct (and TOGRASP_VLM_API_KEY if the server needs one); "
                "`tograsp doctor` shows what is set."))
        base_url, model = values["base_url"], values["model"]
        if base_url is None or model is None:  # ``missing`` above names both; this narrows the types
            raise ConfigError(describe("VLM endpoint", "a base URL and a model", "unset"))
        if "allow_insecure_http" not in overrides:
            flag = env.get(VLM_INSECURE_HTTP_ENV, "").strip().lower()
            if flag not in _TRUE | _FALSE:
                raise ConfigError(describe(VLM_INSECURE_HTTP_ENV, "1, true, yes, on, 0, false, no, off or unset",
                                           repr(env.get(VLM_INSECURE_HTTP_ENV))))
            overrides["allow_insecure_http"] = flag in _TRUE
        return cls(base_url=base_url, model=model, api_key=values["api_key"], **overrides)


@dataclass(frozen=True)
class ChatReply:
    """One chat completion.

    Attributes
    ----------
    text : str
        The first choice's message content, exactly as received.
    model : str
        The model that answered, as the server reported it.
    duration_s : float
        Wall time of the call in seconds, retries and backoff included.
    attempts : int
        HTTP requests made (1 when the first one succeeded).
    finish_reason : str or None
        The first choice's ``finish_reason`` (``"stop"``; ``"length"`` means truncated).
    usage : dict
        The server's token counts (``prompt_tokens``, ``completion_tokens`` ...); may be empty.
    """

    text: str
    model: str
    duration_s: float
    attempts: int
    finish_reason: str | None = None
    usage: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class ChatClient(Protocol):
    """What the reasoning stages need from a chat model; outside packages need not subclass."""

    @property
    def name(self) -> str:
        """A name for records, e.g. ``"vlm:gpt-4o"`` or ``"replay"``."""
        ...

    def chat(self, messages: list[dict[str, Any]], schema: dict[str, Any] | None = None,
             schema_name: str = "reply") -> ChatReply:
        """Send OpenAI-format ``messages``; ask for a reply matching the JSON ``schema`` when given."""
        ...


class DeadlineExceededError(BackendUnavailableError):
    """A chat call ran out of time: its own deadline, the decision's, or a wait that would pass one.

    A :class:`~tograsp.core.errors.BackendUnavailableError`, so the reasoning stages answer
    with their recorded fallback, as for an unreachable server.

    Attributes
    ----------
    scope : str
        ``"request"`` (``VLMConfig.deadline_s``) or ``"decision"`` (``VLMConfig.decision_deadline_s``).
    deadline_s : float
        That deadline in seconds.
    """

    def __init__(self, message: str, scope: str = "request", deadline_s: float = math.nan) -> None:
        super().__init__(message)
        self.scope = scope
        self.deadline_s = deadline_s


class ReplyTooLargeError(ModelReplyError):
    """A 2xx reply was longer than ``VLMConfig.max_reply_bytes``; it was cut and is unusable.

    Attributes
    ----------
    record_text : str
        What the decision record keeps instead of the reply: a line marking it as truncated
        (with the limit, the bytes read, the ``Content-Length`` if sent and the SHA-256 of the
        bytes read) followed by the first 64 KiB of the body, key redacted.
    sha256 : str
        Hex SHA-256 of the bytes read (the first ``max_reply_bytes + 1``).
    bytes_read : int
        How many bytes were read before the reply was cut.
    """

    def __init__(self, message: str, record_text: str = "", sha256: str = "", bytes_read: int = 0) -> None:
        super().__init__(message)
        self.record_text = record_text
        self.sha256 = sha256
        self.bytes_read = bytes_read


class DecisionBudget:
    """Wall time shared by every chat call of one pipeline decision.

    Made by :meth:`OpenAICompatibleClient.new_decision`, which starts the clock; as a
    context manager it also ends the decision on exit (later calls have only their own
    ``deadline_s``).

    Parameters
    ----------
    seconds : float or None
        The budget (> 0); None for no limit.
    clock : callable
        Monotonic seconds (default :func:`time.monotonic`).
    on_exit : callable, optional
        Called with the budget when the ``with`` block ends.
    """

    def __init__(self, seconds: float | None, *, clock: Callable[[], float] = time.monotonic,
                 on_exit: Callable[[DecisionBudget], None] | None = None) -> None:
        if seconds is not None and (not _is_number(seconds) or seconds <= 0):
            raise InputError(describe("seconds", "a finite number of seconds > 0, or None", repr(seconds)))
        self.seconds = None if seconds is None else float(seconds)
        self._clock = clock
        self._on_exit = on_exit
        self.started = clock()

    @property
    def ends_at(self) -> float:
        """The clock value at which the budget runs out (``inf`` without a limit)."""
        return math.inf if self.seconds is None else self.started + self.seconds

    def elapsed(self) -> float:
        """Seconds since the decision started."""
        return self._clock() - self.started

    def remaining(self) -> float:
        """Seconds left (``inf`` without a limit; <= 0 once spent)."""
        return self.ends_at - self._clock()

    @property
    def expired(self) -> bool:
        """Whether the budget is spent."""
        return self.remaining() <= 0

    def __enter__(self) -> DecisionBudget:
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._on_exit is not None:
            self._on_exit(self)

    def __repr__(self) -> str:
        limit = "unlimited" if self.seconds is None else f"{self.seconds:g} s"
        return f"{type(self).__name__}({limit}, elapsed={self.elapsed():.2f} s)"


def start_decision(client: ChatClient | None) -> DecisionBudget | None:
    """Start a new decision on ``client`` when it keeps a decision budget; do nothing otherwise.

    The one call the pipeline makes at the start of each decision, whatever the client:
    :class:`OpenAICompatibleClient` starts a fresh :class:`DecisionBudget`; a
    :class:`ReplayClient`, another :class:`ChatClient` or None are left alone.

    Returns
    -------
    DecisionBudget or None
        The new budget, or None when the client keeps none.
    """
    begin = getattr(client, "new_decision", None)
    if client is None or not callable(begin):
        return None
    budget = begin()
    return budget if isinstance(budget, DecisionBudget) else None


def _check_request(messages: object, schema: object, schema_name: object) -> None:
    if not isinstance(messages, list) or not messages:
        raise InputError(describe("messages", "a non-empty list of {'role', 'content'} dicts",
                                  type(messages).__name__))
    for i, message in enumerate(messages):
        if not isinstance(message, dict) or "role" not in message or "content" not in message:
            got = sorted(message) if isinstance(message, dict) else type(message).__name__
            raise InputError(describe(f"messages[{i}]", "a dict with 'role' and 'content'", got,
                                      "Build user content with text_part() and image_part()."))
    if schema is not None and not isinstance(schema, dict):
        raise InputError(describe("schema", "a JSON Schema dict or None", type(schema).__name__))
    if not isinstance(schema_name, str) or not _SCHEMA_NAME.match(schema_name):
        raise InputError(describe("schema_name", "1-64 characters among letters, digits, '_' and '-'",
                                  repr(schema_name)))


# -- transport ---------------------------------------------------------------------------------------------------

class _Deadline:
    """An instant on the client's clock; :meth:`left` is the timeout of the next socket operation."""

    __slots__ = ("at", "_clock")

    def __init__(self, at: float, clock: Callable[[], float]) -> None:
        self.at = at
        self._clock = clock

    def left(self) -> float:
        """Seconds left; raises TimeoutError once none are."""
        left = self.at - self._clock()
        if left <= 0:
            raise TimeoutError("deadline reached")
        return left


class _BoundedReader(io.RawIOBase):
    """The socket's reads, each with the time left as its timeout."""

    def __init__(self, sock: socket.socket, deadline: _Deadline) -> None:
        super().__init__()
        self._sock = sock
        self._raw = sock.makefile("rb", buffering=0)  # holds a reference: the socket stays open while read
        self._deadline = deadline

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int | None:
        self._sock.settimeout(self._deadline.left())
        return self._raw.readinto(buffer)

    def close(self) -> None:
        if not self.closed:
            self._raw.close()
        super().close()


class _BoundedSocket:
    """A connected socket whose sends and reads (through :meth:`makefile`) end by the deadline."""

    def __init__(self, sock: socket.socket, deadline: _Deadline) -> None:
        self._sock = sock
        self._deadline = deadline

    def makefile(self, mode: str = "rb", *args: Any, **kwargs: Any) -> io.BufferedReader:
        return io.BufferedReader(_BoundedReader(self._sock, self._deadline))

    def sendall(self, data: Any) -> None:
        self._sock.settimeout(self._deadline.left())
        self._sock.sendall(data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


def _bound(connection: http.client.HTTPConnection, deadline: _Deadline, connect: Callable[[], None]) -> None:
    connection.timeout = deadline.left()  # connecting (and a TLS handshake) gets the time left
    connect()
    deadline.left()
    connection.sock = cast(socket.socket, _BoundedSocket(connection.sock, deadline))


class _HTTPConnection(http.client.HTTPConnection):
    def __init__(self, host: str, port: int, deadline: _Deadline) -> None:
        super().__init__(host, port)
        self._deadline = deadline

    def connect(self) -> None:
        _bound(self, self._deadline, super().connect)


class _HTTPSConnection(http.client.HTTPSConnection):
    def __init__(self, host: str, port: int, deadline: _Deadline, context: ssl.SSLContext) -> None:
        super().__init__(host, port, context=context)
        self._deadline = deadline

    def connect(self) -> None:
        _bound(self, self._deadline, super().connect)


@dataclass(frozen=True)
class _Route:
    """Where the requests go: the endpoint directly, or through an http:// proxy."""

    scheme: str
    host: str
    port: int
    target: str  # the request target: the path, or the absolute URL through a plain-http proxy
    host_header: str
    proxy: tuple[str, int] | None = None
    proxy_auth: str | None = field(default=None, repr=False)


def _route(endpoint: str) -> _Route:
    parts = urllib.parse.urlsplit(endpoint)
    host = parts.hostname or ""
    port = parts.port or (443 if parts.scheme == "https" else 80)
    path = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    host_header = parts.netloc.rpartition("@")[2]
    if is_loopback_host(host) or urllib.request.proxy_bypass(host):
        return _Route(parts.scheme, host, port, path, host_header)
    proxy_url = urllib.request.getproxies().get(parts.scheme)
    if not proxy_url:
        return _Route(parts.scheme, host, port, path, host_header)
    proxy = urllib.parse.urlsplit(proxy_url if "://" in proxy_url else f"http://{proxy_url}")
    if proxy.scheme != "http" or not proxy.hostname:
        logger.warning("the %s proxy is not an http:// proxy; connecting to %s directly", parts.scheme, host)
        return _Route(parts.scheme, host, port, path, host_header)
    auth = None
    if proxy.username is not None:
        user_pass = f"{urllib.parse.unquote(proxy.username)}:{urllib.parse.unquote(proxy.password or '')}"
        auth = "Basic " + base64.b64encode(user_pass.encode()).decode("ascii")
    target = endpoint if parts.scheme == "http" else path
    return _Route(parts.scheme, host, port, target, host_header, (proxy.hostname, proxy.port or 80), auth)


@dataclass(frozen=True)
class _Exchange:
    """One HTTP answer: status, headers and the body, cut after ``limit`` bytes."""

    status: int
    reason: str
    headers: http.client.HTTPMessage
    body: bytes
    cut: bool


def _read_capped(response: http.client.HTTPResponse, limit: int, deadline: _Deadline) -> tuple[bytes, bool]:
    """Read the body in chunks up to ``limit`` bytes; (the bytes read, whether there were more)."""
    chunks: list[bytes] = []
    total = 0
    while True:
        deadline.left()
        chunk = response.read(min(_CHUNK_BYTES, limit + 1 - total))
        if not chunk:
            return b"".join(chunks), False
        chunks.append(chunk)
        total += len(chunk)
        if total > limit:
            return b"".join(chunks), True


@dataclass(frozen=True)
class _Limit:
    """One of the clocks a call runs against."""

    scope: str  # "attempt", "request" or "decision"
    seconds: float
    at: float

    @property
    def setting(self) -> str:
        return {"attempt": "timeout_s", "request": "deadline_s", "decision": "decision_deadline_s"}[self.scope]


class OpenAICompatibleClient:
    """Chat completions from any server that speaks the OpenAI HTTP API.

    Parameters
    ----------
    config : VLMConfig
        Endpoint, model, key, deadlines, retries and the reply size limit.
    sleep : callable, optional
        Called with the wait in seconds before each retry (default :func:`time.sleep`).
    clock : callable, optional
        Monotonic seconds for deadlines and durations (default :func:`time.monotonic`).

    Notes
    -----
    Proxies follow the usual ``http_proxy`` / ``https_proxy`` / ``no_proxy`` variables,
    read when the client is made; loopback endpoints never use a proxy.

    The decision budget (:meth:`new_decision`) belongs to the client: use one client per
    thread when decisions run concurrently.
    """

    def __init__(self, config: VLMConfig, *, sleep: Callable[[float], None] = time.sleep,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not isinstance(config, VLMConfig):
            raise InputError(describe("config", "a VLMConfig", type(config).__name__,
                                      "Build one with VLMConfig(...) or VLMConfig.from_env()."))
        self.config = config
        self._sleep = sleep
        self._clock = clock
        self._route = _route(config.endpoint)
        self._ssl = ssl.create_default_context() if self._route.scheme == "https" else None
        self._decision: DecisionBudget | None = None

    @property
    def name(self) -> str:
        """``"vlm:<model>"``."""
        return f"vlm:{self.config.model}"

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.config!r})"

    # -- decisions ---------------------------------------------------------------------------------------------

    def new_decision(self, deadline_s: float | None = None) -> DecisionBudget:
        """Start the budget of a new decision now, replacing the previous one.

        Every :meth:`chat` call from now on also ends by the budget's end; once it is spent,
        calls fail at once with :class:`DeadlineExceededError` (the stages then fall back).

        Parameters
        ----------
        deadline_s : float, optional
            The budget in seconds (default ``config.decision_deadline_s``; None there: no limit).

        Returns
        -------
        DecisionBudget
            Also a context manager that ends the decision on exit.
        """
        seconds = self.config.decision_deadline_s if deadline_s is None else deadline_s
        budget = DecisionBudget(seconds, clock=self._clock, on_exit=self._end)
        self._decision = budget
        logger.debug("%s: new decision, budget %s", self.name, "unlimited" if seconds is None else f"{seconds:g} s")
        return budget

    def end_decision(self) -> None:
        """End the current decision: later calls have only their own ``deadline_s``."""
        self._decision = None

    @property
    def decision(self) -> DecisionBudget | None:
        """The current decision's budget, or None outside a decision."""
        return self._decision

    def _end(self, budget: DecisionBudget) -> None:
        if self._decision is budget:
            self._decision = None

    # -- requests ----------------------------------------------------------------------------------------------

    def request_body(self, messages: list[dict[str, Any]], schema: dict[str, Any] | None = None,
                     schema_name: str = "reply") -> dict[str, Any]:
        """The JSON body :meth:`chat` sends (for records and debugging; holds no key)."""
        _check_request(messages, schema, schema_name)
        cfg = self.config
        body: dict[str, Any] = {"model": cfg.model, "messages": messages,
                                "temperature": cfg.temperature, "max_tokens": cfg.max_tokens}
        if schema is not None and cfg.response_format == "json_schema":
            body["response_format"] = {"type": "json_schema",
                                       "json_schema": {"name": schema_name, "schema": schema, "strict": True}}
        elif schema is not None and cfg.response_format == "json_object":
            body["response_format"] = {"type": "json_object"}
        return body

    def chat(self, messages: list[dict[str, Any]], schema: dict[str, Any] | None = None,
             schema_name: str = "reply") -> ChatReply:
        """Send one chat completion request, retrying transient failures within the deadlines.

        Parameters
        ----------
        messages : list of dict
            OpenAI chat messages (``{"role": ..., "content": str | list of parts}``).
        schema : dict, optional
            JSON Schema the reply must follow; sent per ``config.response_format``.
        schema_name : str
            The schema's name in ``response_format.json_schema.name``.

        Returns
        -------
        ChatReply

        Raises
        ------
        InputError
            If the messages or schema are malformed or not JSON-serialisable.
        DeadlineExceededError
            When ``deadline_s`` or the decision's budget ran out, or a wait before a retry
            (backoff or ``Retry-After``) would not end before one of them.
        BackendUnavailableError
            After the last failed attempt (connection refused, timeout, HTTP error); a
            redirect, and HTTP 4xx other than 408/409/429, fail at once.
        ReplyTooLargeError
            If a 2xx reply is longer than ``max_reply_bytes`` (it is cut and not parsed).
        ModelReplyError
            If a 2xx reply is not JSON or has no string ``choices[0].message.content``.
        """
        body = self.request_body(messages, schema, schema_name)
        try:
            data = json.dumps(body).encode("utf-8")
        except (TypeError, ValueError) as exc:
            raise InputError(describe("messages", "JSON-serialisable content (str, list, dict, numbers)", str(exc),
                                      "Encode images with image_part(); do not pass numpy arrays.")) from exc
        cfg = self.config
        headers = {"Content-Type": "application/json", "Accept": "application/json", "Connection": "close",
                   "User-Agent": "tograsp-vlm-client", "Host": self._route.host_header}
        if cfg.api_key:
            headers["Authorization"] = f"Bearer {cfg.api_key}"
        if self._route.proxy_auth and self._route.scheme == "http":
            headers["Proxy-Authorization"] = self._route.proxy_auth
        logger.debug("POST %s model=%s messages=%d schema=%s bytes=%d", cfg.endpoint, cfg.model, len(messages),
                     schema_name if schema is not None else None, len(data))
        start = self._clock()
        overall = [_Limit("request", cfg.deadline_s, start + cfg.deadline_s)]
        if self._decision is not None and self._decision.seconds is not None:
            overall.append(_Limit("decision", self._decision.seconds, self._decision.ends_at))
        attempts_allowed = cfg.max_retries + 1
        for attempt in range(1, attempts_allowed + 1):
            now = self._clock()
            limit = min([_Limit("attempt", cfg.timeout_s, now + cfg.timeout_s), *overall], key=lambda lim: lim.at)
            if limit.at <= now:  # only an overall limit can be spent before the attempt starts
                raise self._deadline_error(limit, attempt - 1, "before this attempt was sent" if attempt > 1
                                           else "before the request was sent")
            try:
                exchange = self._exchange(data, headers, _Deadline(limit.at, self._clock))
            except (TimeoutError, OSError, http.client.HTTPException) as exc:
                timed_out = isinstance(exc, TimeoutError) or "timed out" in str(exc)
                if timed_out and limit.scope != "attempt":
                    raise self._deadline_error(limit, attempt, "no complete reply in time") from exc
                problem = (f"no reply: timed out after {cfg.timeout_s:g} s" if timed_out
                           else _connection_problem(exc))
                if isinstance(exc, ssl.SSLCertVerificationError):
                    raise BackendUnavailableError(self._unavailable(
                        problem, attempt, "The server's TLS certificate was not accepted; check the host name in "
                        f"{VLM_ENV['base_url'][0]}, or point SSL_CERT_FILE at the CA bundle that signed it.")) from exc
                if attempt < attempts_allowed:
                    self._wait(attempt, problem, self._backoff(attempt), "backoff", overall)
                    continue
                fix = (f"Raise timeout_s (now {cfg.timeout_s:g} s) or check that the server is not overloaded."
                       if timed_out else
                       f"Check that the server is running and that {VLM_ENV['base_url'][0]} points at it "
                       "(it usually ends in /v1).")
                raise BackendUnavailableError(self._unavailable(problem, attempt, fix)) from exc
            status = exchange.status
            if 300 <= status < 400:
                location = exchange.headers.get("Location") or "(no Location header)"
                problem = (f"HTTP {status} {exchange.reason}: a redirect to {self._excerpt(location)}, "
                           "not followed (credentials go to the endpoint only)")
                raise BackendUnavailableError(self._unavailable(
                    problem, attempt, f"Set {VLM_ENV['base_url'][0]} to the address the server redirects to, "
                    "if you trust it (https:// for a remote host)."))
            if not 200 <= status < 300:
                problem = f"HTTP {status} {exchange.reason}: {self._server_message(exchange.body)}"
                retry = status in _RETRY_STATUSES or status >= 500
                if retry and attempt < attempts_allowed:
                    asked = _retry_after_s(exchange.headers)
                    if asked is None:
                        self._wait(attempt, problem, self._backoff(attempt), "backoff", overall)
                    else:
                        self._wait(attempt, problem, asked, "Retry-After", overall)
                    continue
                raise BackendUnavailableError(self._unavailable(problem, attempt, _status_fix(status)))
            duration = self._clock() - start
            if exchange.cut:
                raise self._too_large(exchange)
            reply = self._parse(exchange.body, status, attempt, duration)
            logger.info("%s answered in %.2f s after %d attempt(s) (finish_reason=%s)", reply.model, duration,
                        attempt, reply.finish_reason)
            if reply.finish_reason == "length":
                logger.warning("the reply of %s was cut at max_tokens=%d; raise VLMConfig.max_tokens",
                               reply.model, cfg.max_tokens)
            return reply
        raise AssertionError("unreachable")  # pragma: no cover

    # -- helpers ---------------------------------------------------------------------------------------------

    def _exchange(self, data: bytes, headers: dict[str, str], deadline: _Deadline) -> _Exchange:
        """One POST over a fresh connection; every socket operation ends by ``deadline``."""
        route = self._route
        host, port = route.proxy or (route.host, route.port)
        connection: http.client.HTTPConnection
        if route.scheme == "https":
            assert self._ssl is not None
            connection = _HTTPSConnection(host, port, deadline, self._ssl)
            if route.proxy is not None:
                tunnel = {"Proxy-Authorization": route.proxy_auth} if route.proxy_auth else None
                connection.set_tunnel(route.host, route.port, headers=tunnel)
        else:
            connection = _HTTPConnection(host, port, deadline)
        try:
            connection.request("POST", route.target, body=data, headers=headers)
            response = connection.getresponse()
            ok = 200 <= response.status < 300
            body, cut = _read_capped(response, self.config.max_reply_bytes if ok else _ERROR_BODY_BYTES, deadline)
            return _Exchange(response.status, response.reason, response.headers, body, cut and ok)
        finally:
            connection.close()

    def _backoff(self, attempt: int) -> float:
        return float(self.config.retry_backoff_s * 2 ** (attempt - 1))

    def _wait(self, attempt: int, problem: str, delay: float, source: str, overall: list[_Limit]) -> None:
        """Sleep ``delay`` before the next attempt, or give up when it would not end before an overall limit."""
        now = self._clock()
        limit = min(overall, key=lambda lim: lim.at)
        left = limit.at - now
        if delay >= left:
            reason = (f"the server asks to wait {delay:g} s (Retry-After)" if source == "Retry-After"
                      else f"the next retry is due in {delay:g} s")
            raise self._deadline_error(limit, attempt, f"{reason}, more than the {max(left, 0.0):.2g} s left; "
                                                       f"last problem: {problem}", reached=False)
        logger.warning("%s attempt %d/%d failed (%s); retrying in %.2f s (%s)", self.config.endpoint, attempt,
                       self.config.max_retries + 1, self._redact(problem), delay, source)
        if delay > 0:
            self._sleep(delay)

    def _deadline_error(self, limit: _Limit, attempts: int, detail: str, *, reached: bool = True
                        ) -> DeadlineExceededError:
        plural = "s" if attempts != 1 else ""
        state = "reached" if reached else "would pass"
        got = f"the {limit.scope} deadline of {limit.seconds:g} s {state} after {attempts} attempt{plural}: {detail}"
        fix = (f"Raise VLMConfig.{limit.setting} (now {limit.seconds:g} s), or use a faster model or server; "
               "the stage answers with its fallback meanwhile.")
        message = describe(f"VLM endpoint {self.config.endpoint} (model {self.config.model})",
                           "a 2xx chat.completion reply within the deadline", self._redact(got), fix)
        logger.debug("%s", message)
        return DeadlineExceededError(message, limit.scope, limit.seconds)

    def _too_large(self, exchange: _Exchange) -> ReplyTooLargeError:
        limit = self.config.max_reply_bytes
        digest = hashlib.sha256(exchange.body).hexdigest()
        declared = exchange.headers.get("Content-Length")
        size = f"Content-Length {declared}" if declared else "no Content-Length"
        kept = exchange.body[:_KEPT_BYTES]
        record_text = (f"[truncated reply: longer than max_reply_bytes={limit} ({size}); {len(exchange.body)} "
                       f"bytes read, sha256 {digest}; the first {len(kept)} bytes follow]\n"
                       + self._redact(kept.decode("utf-8", errors="replace")))
        message = describe(f"reply of {self.config.endpoint} (HTTP {exchange.status})",
                           f"at most max_reply_bytes={limit} bytes",
                           f"more ({size}); cut after {len(exchange.body)} bytes, sha256 {digest[:16]}...",
                           "Lower max_tokens, or raise VLMConfig.max_reply_bytes if replies this long are expected.")
        logger.debug("%s", message)
        return ReplyTooLargeError(message, record_text, digest, len(exchange.body))

    def _redact(self, text: str) -> str:
        key = self.config.api_key
        return text.replace(key, _REDACTED) if key else text

    def _excerpt(self, raw: bytes | str) -> str:
        text = raw.decode("utf-8", errors="replace") if isinstance(raw, bytes) else raw
        text = self._redact(" ".join(text.split()))
        if len(text) > _EXCERPT_CHARS:
            text = text[:_EXCERPT_CHARS - 3] + "..."
        return text or "(empty body)"

    def _server_message(self, body: bytes) -> str:
        """The server's own error message (OpenAI, vLLM, Ollama, FastAPI shapes), else the body; excerpted."""
        try:
            document = json.loads(body.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):  # not JSON, too deep, an over-long integer
            return self._excerpt(body)
        message: object = None
        if isinstance(document, dict):
            error = document.get("error")
            message = error.get("message") if isinstance(error, dict) else error
            if not isinstance(message, str) or not message:
                message = document.get("message") or document.get("detail")
        if isinstance(message, str) and message:
            return self._excerpt(message)
        if message:
            return self._excerpt(json.dumps(message))
        return self._excerpt(body)

    def _unavailable(self, problem: str, attempts: int, fix: str) -> str:
        plural = "s" if attempts != 1 else ""
        return describe(f"VLM endpoint {self.config.endpoint} (model {self.config.model})",
                        "a 2xx chat.completion reply", f"after {attempts} attempt{plural}, {self._redact(problem)}",
                        fix)

    def _parse(self, payload: bytes, status: int, attempts: int, duration: float) -> ChatReply:
        where = f"reply of {self.config.endpoint} (HTTP {status})"
        try:
            document = json.loads(payload.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError):  # not JSON, too deep, an over-long integer
            raise ModelReplyError(describe(where, "a chat.completion JSON object", self._excerpt(payload),
                                           "Check that the base URL is an OpenAI-compatible API root "
                                           "(it usually ends in /v1).")) from None
        choices = document.get("choices") if isinstance(document, dict) else None
        first = choices[0] if isinstance(choices, list) and choices else None
        message = first.get("message") if isinstance(first, dict) else None
        content = message.get("content") if isinstance(message, dict) else None
        if not isinstance(content, str):
            refusal = message.get("refusal") if isinstance(message, dict) else None
            got = (f"a refusal: {self._excerpt(str(refusal))}" if refusal else
                   f"{self._excerpt(payload)}")
            raise ModelReplyError(describe(where, "choices[0].message.content as a string", got,
                                           "Check that the model supports this request (images, structured "
                                           "output); try response_format='json_object' or 'none'."))
        usage = document.get("usage")
        finish = first.get("finish_reason") if isinstance(first, dict) else None
        return ChatReply(text=content, model=str(document.get("model") or self.config.model),
                         duration_s=duration, attempts=attempts,
                         finish_reason=finish if isinstance(finish, str) else None,
                         usage=dict(usage) if isinstance(usage, dict) else {})


def _retry_after_s(headers: http.client.HTTPMessage) -> float | None:
    """The wait a server asks for: ``retry-after-ms``, or ``Retry-After`` in seconds or as an HTTP date."""
    millis = headers.get("retry-after-ms")
    if millis:
        try:
            value = float(millis) / 1000.0
        except ValueError:
            value = math.nan
        if math.isfinite(value) and value >= 0:
            return value
    text = (headers.get("Retry-After") or "").strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        pass
    else:
        return value if math.isfinite(value) and value >= 0 else None
    try:
        when = email.utils.parsedate_to_datetime(text)
    except (TypeError, ValueError, IndexError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return max(0.0, when.timestamp() - time.time())


def _connection_problem(exc: BaseException) -> str:
    return f"no reply: {type(exc).__name__}: {exc}"


def _status_fix(status: int) -> str:
    if status in (401, 403):
        return (f"Check the API key in {' or '.join(VLM_ENV['api_key'])}; it must be one this server accepts "
                "(local servers usually need none).")
    if status == 404:
        return (f"Check {VLM_ENV['base_url'][0]} (the API root usually ends in /v1) and that "
                f"{VLM_ENV['model'][0]} names a model the server serves.")
    if status in (400, 422):
        return ("The server rejected the request; if it does not support strict JSON schemas or images, "
                "set response_format='json_object' or 'none', or choose a vision model.")
    if status == 429:
        return "The server is rate limiting; retry later or raise max_retries and retry_backoff_s."
    if status >= 500:
        return "The server failed; check its logs, retry later or raise max_retries."
    return f"Check {VLM_ENV['base_url'][0]} and the server's documentation."


class ReplayClient:
    """A :class:`ChatClient` that answers with recorded replies, in order.

    Parameters
    ----------
    replies : sequence of str
        The replies' texts, one per expected :meth:`chat` call.
    name : str
        The client's name in records.

    Attributes
    ----------
    requests : list of dict
        One ``{"messages", "schema", "schema_name"}`` entry per call, in order.
    """

    def __init__(self, replies: Sequence[str], name: str = "replay") -> None:
        if isinstance(replies, str) or not isinstance(replies, Sequence):
            raise InputError(describe("replies", "a sequence of reply strings", type(replies).__name__,
                                      "Wrap a single reply in a list."))
        for i, reply in enumerate(replies):
            if not isinstance(reply, str):
                raise InputError(describe(f"replies[{i}]", "a string", type(reply).__name__))
        if not isinstance(name, str) or not name:
            raise InputError(describe("name", "a non-empty string", repr(name)))
        self._replies = tuple(replies)
        self._name = name
        self._next = 0
        self.requests: list[dict[str, Any]] = []

    @property
    def name(self) -> str:
        """The name given at construction."""
        return self._name

    @property
    def remaining(self) -> int:
        """Replies not yet returned."""
        return len(self._replies) - self._next

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self._name!r}, replies={len(self._replies)}, remaining={self.remaining})"

    def chat(self, messages: list[dict[str, Any]], schema: dict[str, Any] | None = None,
             schema_name: str = "reply") -> ChatReply:
        """Return the next recorded reply and record the request.

        Raises
        ------
        ModelReplyError
            When every recorded reply has been returned already.
        """
        _check_request(messages, schema, schema_name)
        self.requests.append({"messages": messages, "schema": schema, "schema_name": schema_name})
        if self._next >= len(self._replies):
            raise ModelReplyError(describe(
                f"ReplayClient {self._name!r}", f"at most {len(self._replies)} chat call(s), one per recorded reply",
                f"call {len(self.requests)}",
                "Record one reply per model call of the run being replayed (the run asked the model more often)."))
        text = self._replies[self._next]
        self._next += 1
        logger.debug("%s replays reply %d/%d", self._name, self._next, len(self._replies))
        return ChatReply(text=text, model=self._name, duration_s=0.0, attempts=1, finish_reason="stop", usage={})


def text_part(text: str) -> dict[str, Any]:
    """The OpenAI content part ``{"type": "text", "text": text}``."""
    if not isinstance(text, str):
        raise InputError(describe("text", "a string", type(text).__name__))
    return {"type": "text", "text": text}


def image_part(rgb: np.ndarray) -> dict[str, Any]:
    """An (H, W, 3) uint8 RGB image as an OpenAI ``image_url`` content part (lossless PNG data URL).

    Parameters
    ----------
    rgb : numpy.ndarray, shape (H, W, 3), uint8
        The image in RGB channel order.

    Returns
    -------
    dict
        ``{"type": "image_url", "image_url": {"url": "data:image/png;base64,..."}}``.

    Raises
    ------
    InputError
        If the array is not (H, W, 3) uint8 or is empty.
    """
    from PIL import Image

    from tograsp.core.geometry import check_rgb

    image = check_rgb(rgb)
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise InputError(describe("rgb", "a non-empty (H, W, 3) image", f"shape {image.shape}"))
    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buffer, format="PNG")
    encoded = base64.b64encode(buffer.getvalue()).decode("ascii")
    return {"type": "image_url", "image_url": {"url": f"data:image/png;base64,{encoded}"}}
