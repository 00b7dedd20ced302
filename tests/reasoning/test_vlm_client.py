"""The OpenAI-compatible VLM client against a real local HTTP server, the replay client and the config."""

from __future__ import annotations

import base64
import email.utils
import hashlib
import io
import json
import logging
import re
import socket
import time

import numpy as np
import pytest
from PIL import Image

from tests.reasoning.openai_server import Delay, Drip, FakeOpenAIServer, Redirect, chat_completion
from tograsp import diagnostics
from tograsp.core.errors import BackendUnavailableError, ConfigError, InputError, ModelReplyError
from tograsp.core.records import Descriptor
from tograsp.core.serialization import to_jsonable
from tograsp.reasoning.critic import vlm_critic
from tograsp.reasoning.critic_reply import critic_json_schema
from tograsp.reasoning.vlm_client import (
    OPENAI_BASE_URL,
    VLM_ENV,
    VLM_INSECURE_HTTP_ENV,
    ChatClient,
    ChatReply,
    DeadlineExceededError,
    DecisionBudget,
    OpenAICompatibleClient,
    ReplayClient,
    ReplyTooLargeError,
    VLMConfig,
    image_part,
    is_loopback_host,
    start_decision,
    text_part,
)
from tograsp.reasoning.vlm_reasoner import vlm_parse

KEY = "sk-test-secret-0123456789abcdef"
REPLY = '{"functional_constraint": "keep the rim clear", "kinematic_analysis": "side", "ranked_ids": [2, 1], ' \
        '"reasoning": "2 holds the handle"}'


def _config(base_url: str, **fields) -> VLMConfig:
    fields = {"timeout_s": 2.0, "max_retries": 0, "retry_backoff_s": 0.0, **fields}
    return VLMConfig(base_url, "qwen2.5-vl-7b", **fields)


def _image() -> np.ndarray:
    rng = np.random.default_rng(7)
    return rng.integers(0, 256, size=(12, 17, 3), dtype=np.uint8)


def _messages(rgb: np.ndarray) -> list[dict]:
    return [{"role": "system", "content": "Rank the grasp candidates."},
            {"role": "user", "content": [text_part("Task: pour from the mug"), image_part(rgb)]}]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _assert_no_key(*texts: str) -> None:
    for text in texts:
        assert KEY not in text


# -- request shape --------------------------------------------------------------------------------------------------

def test_request_shape_with_key_image_and_schema(caplog):
    caplog.set_level(logging.DEBUG, logger="tograsp")
    rgb = _image()
    schema = critic_json_schema([1, 2])
    with FakeOpenAIServer([REPLY], api_key=KEY, model="qwen2.5-vl-7b-instruct-awq") as server:
        client = OpenAICompatibleClient(_config(server.base_url, api_key=KEY, temperature=0.2, max_tokens=300))
        reply = client.chat(_messages(rgb), schema=schema, schema_name="critic")
    assert isinstance(reply, ChatReply)
    assert reply.text == REPLY and json.loads(reply.text)["ranked_ids"] == [2, 1]
    assert reply.model == "qwen2.5-vl-7b-instruct-awq"
    assert reply.attempts == 1 and reply.finish_reason == "stop" and reply.duration_s > 0
    assert reply.usage["total_tokens"] == reply.usage["prompt_tokens"] + reply.usage["completion_tokens"] > 0

    (request,) = server.requests
    assert (request.method, request.path) == ("POST", "/v1/chat/completions")
    assert request.headers["authorization"] == f"Bearer {KEY}"
    assert request.headers["content-type"] == "application/json"
    body = request.body
    assert body["model"] == "qwen2.5-vl-7b" and body["temperature"] == 0.2 and body["max_tokens"] == 300
    assert body["response_format"] == {"type": "json_schema",
                                       "json_schema": {"name": "critic", "schema": schema, "strict": True}}
    assert body["messages"][0] == {"role": "system", "content": "Rank the grasp candidates."}
    text, image = body["messages"][1]["content"]
    assert text == {"type": "text", "text": "Task: pour from the mug"}
    url = image["image_url"]["url"]
    assert image["type"] == "image_url" and url.startswith("data:image/png;base64,")
    decoded = np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))).convert("RGB"))
    np.testing.assert_array_equal(decoded, rgb)
    _assert_no_key(repr(client), *(r.getMessage() for r in caplog.records))


@pytest.mark.parametrize(("response_format", "expected"), [
    ("json_schema", "json_schema"), ("json_object", {"type": "json_object"}), ("none", None)])
def test_response_format_follows_the_config_and_no_key_means_no_header(openai_server, response_format, expected):
    openai_server.push("{}", "{}")
    client = OpenAICompatibleClient(_config(openai_server.base_url, response_format=response_format))
    client.chat([{"role": "user", "content": "hi"}], schema={"type": "object"})
    client.chat([{"role": "user", "content": "hi"}])  # no schema: never a response_format
    with_schema, without = (r.body for r in openai_server.requests)
    if expected == "json_schema":
        assert with_schema["response_format"]["json_schema"]["schema"] == {"type": "object"}
        assert with_schema["response_format"]["json_schema"]["name"] == "reply"
    elif expected is None:
        assert "response_format" not in with_schema
    else:
        assert with_schema["response_format"] == expected
    assert "response_format" not in without
    assert all("authorization" not in r.headers for r in openai_server.requests)


def test_base_url_trailing_slash_is_tolerated(openai_server):
    openai_server.push("ok")
    reply = OpenAICompatibleClient(_config(openai_server.base_url + "/")).chat([{"role": "user", "content": "x"}])
    assert reply.text == "ok" and openai_server.requests[0].path == "/v1/chat/completions"


# -- retries and failures -------------------------------------------------------------------------------------------

def test_500_then_success_is_retried(openai_server, caplog):
    caplog.set_level(logging.DEBUG, logger="tograsp")
    openai_server.push((500, b'{"error": {"message": "overloaded"}}'), REPLY)
    client = OpenAICompatibleClient(_config(openai_server.base_url, api_key=KEY, max_retries=2))
    reply = client.chat([{"role": "user", "content": "rank"}])
    assert reply.attempts == 2 and reply.text == REPLY
    assert len(openai_server.requests) == 2 and openai_server.pending == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "HTTP 500" in warnings[0] and "attempt 1/3" in warnings[0]
    _assert_no_key(*(r.getMessage() for r in caplog.records))


def test_backoff_doubles_and_the_last_failure_is_raised(openai_server):
    openai_server.push((503, b"upstream down"), (429, b"slow down"), (502, b"bad gateway"))
    sleeps: list[float] = []
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=2, retry_backoff_s=0.5),
                                    sleep=sleeps.append)
    with pytest.raises(BackendUnavailableError, match=r"after 3 attempts, HTTP 502 .*bad gateway") as info:
        client.chat([{"role": "user", "content": "x"}])
    assert sleeps == [0.5, 1.0]
    assert len(openai_server.requests) == 3
    assert openai_server.base_url + "/chat/completions" in str(info.value)


@pytest.mark.parametrize("status", [400, 403, 404, 422])
def test_other_4xx_are_not_retried(openai_server, status):
    openai_server.push((status, b'{"error": {"message": "nope"}}'), "never sent")
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=3))
    with pytest.raises(BackendUnavailableError, match=rf"HTTP {status} .*nope"):
        client.chat([{"role": "user", "content": "x"}])
    assert len(openai_server.requests) == 1 and openai_server.pending == 1


def test_401_is_not_retried_and_never_shows_the_key(caplog):
    caplog.set_level(logging.DEBUG, logger="tograsp")
    with FakeOpenAIServer(["unused"], api_key="sk-the-right-one") as server:
        client = OpenAICompatibleClient(_config(server.base_url, api_key=KEY, max_retries=3))
        with pytest.raises(BackendUnavailableError) as info:
            client.chat([{"role": "user", "content": "x"}])
    message = str(info.value)
    assert "401" in message and "TOGRASP_VLM_API_KEY" in message
    assert "Incorrect API key provided: <redacted>" in message  # the server echoed the key; it was redacted
    assert len(server.requests) == 1 and server.pending == 1
    _assert_no_key(message, repr(info.value.args), *(r.getMessage() for r in caplog.records))


def test_wrong_base_url_gives_404_with_a_hint(openai_server):
    client = OpenAICompatibleClient(_config(openai_server.base_url.removesuffix("/v1")))
    with pytest.raises(BackendUnavailableError, match=r"HTTP 404.*TOGRASP_VLM_BASE_URL .*/v1"):
        client.chat([{"role": "user", "content": "x"}])
    assert openai_server.requests[0].path == "/chat/completions"


@pytest.mark.parametrize(("body", "match"), [
    (b"<html>not json</html>", r"chat.completion JSON object, got <html>not json"),
    (b'{"object": "chat.completion", "choices": []}', r"choices\[0\].message.content as a string"),
    (b'{"choices": [{"message": {"role": "assistant", "content": null, "refusal": "I cannot"}}]}',
     r"refusal: I cannot"),
])
def test_unusable_2xx_body_raises_model_reply_error(openai_server, body, match):
    openai_server.push((200, body), "never sent")
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=2))
    with pytest.raises(ModelReplyError, match=match):
        client.chat([{"role": "user", "content": "x"}])
    assert len(openai_server.requests) == 1  # a bad reply is not a transport failure: no retry


def test_timeout_raises_backend_unavailable(openai_server):
    openai_server.push(Delay(1.0, then="late"))
    client = OpenAICompatibleClient(_config(openai_server.base_url, timeout_s=0.2))
    start = time.perf_counter()
    with pytest.raises(BackendUnavailableError, match=r"timed out after 0.2 s.*Raise timeout_s"):
        client.chat([{"role": "user", "content": "x"}])
    assert time.perf_counter() - start < 0.9


def test_timeout_then_success_is_retried(openai_server):
    openai_server.push(1.0, "in time")
    client = OpenAICompatibleClient(_config(openai_server.base_url, timeout_s=0.2, max_retries=1))
    reply = client.chat([{"role": "user", "content": "x"}])
    assert reply.text == "in time" and reply.attempts == 2


def test_connection_refused_raises_backend_unavailable():
    url = f"http://127.0.0.1:{_free_port()}/v1"
    client = OpenAICompatibleClient(_config(url, api_key=KEY, max_retries=1))
    with pytest.raises(BackendUnavailableError, match=r"after 2 attempts, no reply: .*Connection ?Refused") as info:
        client.chat([{"role": "user", "content": "x"}])
    assert url + "/chat/completions" in str(info.value) and "TOGRASP_VLM_BASE_URL" in str(info.value)
    _assert_no_key(str(info.value))


def test_bad_messages_are_input_errors(openai_server):
    client = OpenAICompatibleClient(_config(openai_server.base_url))
    with pytest.raises(InputError, match="non-empty list"):
        client.chat([])
    with pytest.raises(InputError, match=r"messages\[0\].*'role' and 'content'"):
        client.chat([{"text": "hi"}])
    with pytest.raises(InputError, match="JSON-serialisable"):
        client.chat([{"role": "user", "content": np.zeros(3)}])
    with pytest.raises(InputError, match="schema_name"):
        client.chat([{"role": "user", "content": "x"}], schema={}, schema_name="has spaces")
    assert openai_server.requests == []


# -- config -------------------------------------------------------------------------------------------------------

def test_from_env_reads_tograsp_then_openai_names():
    config = VLMConfig.from_env({"TOGRASP_VLM_BASE_URL": "http://localhost:8000/v1", "TOGRASP_VLM_MODEL": "m1",
                                 "TOGRASP_VLM_API_KEY": KEY, "OPENAI_BASE_URL": "http://other/v1",
                                 "OPENAI_API_KEY": "sk-other"})
    assert (config.base_url, config.model, config.api_key) == ("http://localhost:8000/v1", "m1", KEY)
    config = VLMConfig.from_env({"OPENAI_BASE_URL": "https://api.openai.com/v1", "TOGRASP_VLM_MODEL": "gpt-4o",
                                 "OPENAI_API_KEY": KEY, "TOGRASP_VLM_API_KEY": ""}, timeout_s=5.0)
    assert (config.base_url, config.model, config.api_key, config.timeout_s) == (
        "https://api.openai.com/v1", "gpt-4o", KEY, 5.0)
    assert VLMConfig.from_env({"TOGRASP_VLM_BASE_URL": "http://127.0.0.1/v1", "TOGRASP_VLM_MODEL": "m"}).api_key is None


def test_from_env_reads_os_environ_by_default(monkeypatch):
    for names in VLM_ENV.values():
        for name in names:
            monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("TOGRASP_VLM_BASE_URL", "http://127.0.0.1:9/v1")
    monkeypatch.setenv("TOGRASP_VLM_MODEL", "env-model")
    assert VLMConfig.from_env().model == "env-model"


def test_from_env_lists_what_is_missing():
    with pytest.raises(ConfigError, match=r"got unset: TOGRASP_VLM_BASE_URL, OPENAI_BASE_URL, TOGRASP_VLM_MODEL\. "
                                          r"Export"):
        VLMConfig.from_env({})
    with pytest.raises(ConfigError, match=r"got unset: TOGRASP_VLM_MODEL\. Export"):
        VLMConfig.from_env({"OPENAI_API_KEY": KEY})
    with pytest.raises(ConfigError) as info:
        VLMConfig.from_env({"OPENAI_BASE_URL": "http://h/v1", "TOGRASP_VLM_MODEL": "", "TOGRASP_VLM_API_KEY": KEY})
    assert "got unset: TOGRASP_VLM_MODEL." in str(info.value)
    _assert_no_key(str(info.value))


def test_a_key_without_a_base_url_means_openai():
    config = VLMConfig.from_env({"OPENAI_API_KEY": KEY, "TOGRASP_VLM_MODEL": "gpt-4o"})
    assert config.base_url == OPENAI_BASE_URL and config.api_key == KEY
    local = VLMConfig.from_env({"TOGRASP_VLM_BASE_URL": "http://127.0.0.1:8000/v1", "TOGRASP_VLM_MODEL": "m"})
    assert local.base_url == "http://127.0.0.1:8000/v1" and local.api_key is None


def test_the_key_stays_out_of_repr_and_records():
    config = _config("http://127.0.0.1:9/v1", api_key=KEY)
    _assert_no_key(repr(config), repr(OpenAICompatibleClient(config)), json.dumps(to_jsonable(config)))
    assert "api_key" not in to_jsonable(config) and to_jsonable(config)["model"] == "qwen2.5-vl-7b"
    body = OpenAICompatibleClient(config).request_body([{"role": "user", "content": "x"}])
    _assert_no_key(json.dumps(body))


@pytest.mark.parametrize(("fields", "match"), [
    ({"base_url": "localhost:8000/v1"}, "http:// or https://"),
    ({"base_url": ""}, "non-empty URL"),
    ({"model": " "}, "non-empty model name"),
    ({"timeout_s": 0}, "timeout_s"),
    ({"max_retries": -1}, "max_retries"),
    ({"max_retries": 1.5}, "max_retries"),
    ({"retry_backoff_s": float("nan")}, "retry_backoff_s"),
    ({"temperature": 3.0}, r"temperature: expected a number in \[0, 2\]"),
    ({"max_tokens": 0}, "max_tokens"),
    ({"response_format": "xml"}, r"one of \['json_schema', 'json_object', 'none'\], got 'xml'"),
    ({"api_key": ""}, "api_key: expected a non-empty string or None"),
    ({"base_url": "http://localhost:port/v1"}, "http:// or https://"),
    ({"deadline_s": 0}, "deadline_s: expected a finite number of seconds > 0"),
    ({"deadline_s": float("inf")}, "deadline_s"),
    ({"decision_deadline_s": -1.0}, r"decision_deadline_s: expected .*, or None"),
    ({"max_reply_bytes": 100}, r"max_reply_bytes: expected an integer >= 1024"),
    ({"max_reply_bytes": 2.0**20}, "max_reply_bytes"),
    ({"allow_insecure_http": "yes"}, "allow_insecure_http: expected True or False"),
])
def test_config_validation(fields, match):
    values = {"base_url": "http://localhost:8000/v1", "model": "m", **fields}
    with pytest.raises(ConfigError, match=match):
        VLMConfig(**values)


def test_a_wrongly_typed_key_is_not_echoed():
    secret = b"sk-bytes-secret-value"
    with pytest.raises(ConfigError) as info:
        VLMConfig("http://localhost:8000/v1", "m", api_key=secret)
    assert "bytes" in str(info.value) and "sk-bytes-secret-value" not in str(info.value)


def test_diagnostics_uses_the_clients_variables():
    assert diagnostics.VLM_ENV is VLM_ENV
    status = diagnostics.vlm_endpoint_status({"OPENAI_BASE_URL": "http://h/v1", "TOGRASP_VLM_MODEL": "m"})
    assert status["configured"] and status["variables"]["base_url"] == "OPENAI_BASE_URL"


# -- replay and parts ---------------------------------------------------------------------------------------------

def test_replay_client_returns_replies_in_order_then_fails():
    client = ReplayClient(["first", "second"], name="replay:run-7")
    assert isinstance(client, ChatClient) and client.name == "replay:run-7"
    messages = [{"role": "user", "content": "a"}]
    first = client.chat(messages, schema={"type": "object"}, schema_name="critic")
    second = client.chat([{"role": "user", "content": "b"}])
    assert (first.text, second.text, client.remaining) == ("first", "second", 0)
    assert first.model == "replay:run-7" and first.attempts == 1
    assert client.requests[0] == {"messages": messages, "schema": {"type": "object"}, "schema_name": "critic"}
    assert client.requests[1]["messages"][0]["content"] == "b"
    with pytest.raises(ModelReplyError, match=r"at most 2 chat call\(s\).*got call 3"):
        client.chat(messages)
    assert len(client.requests) == 3


def test_replay_client_rejects_bad_replies():
    with pytest.raises(InputError, match="Wrap a single reply"):
        ReplayClient("just one")
    with pytest.raises(InputError, match=r"replies\[1\]: expected a string"):
        ReplayClient(["ok", 3])


def test_openai_client_satisfies_the_protocol():
    client = OpenAICompatibleClient(_config("http://127.0.0.1:9/v1"))
    assert isinstance(client, ChatClient) and client.name == "vlm:qwen2.5-vl-7b"


def test_image_part_validates_the_array():
    with pytest.raises(InputError, match="uint8"):
        image_part(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(InputError, match=r"shape \(N, N, 3\)"):
        image_part(np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="non-empty"):
        image_part(np.zeros((0, 4, 3), np.uint8))
    with pytest.raises(InputError, match="a string"):
        text_part(3)


# -- transport hardening: redirects, https, deadlines, Retry-After, reply size -------------------------------------

MARGIN_S = 0.75  # scheduling slack on a busy machine for the timing assertions
SCORES = {1: 0.575, 2: 0.364, 3: 0.232}


def _ask(client: OpenAICompatibleClient) -> ChatReply:
    return client.chat([{"role": "user", "content": "x"}])


def _descriptors() -> list[Descriptor]:
    return [Descriptor(i, (100.0 + i, 50.0), s, 10.0, "neutral", 0.1, "middle") for i, s in SCORES.items()]


@pytest.mark.parametrize("status", [301, 302, 303, 307, 308])
def test_a_redirect_is_an_error_naming_the_location_and_the_key_goes_nowhere_else(status):
    with FakeOpenAIServer(["never asked"]) as elsewhere, FakeOpenAIServer() as endpoint:
        location = f"{elsewhere.base_url}/chat/completions"
        endpoint.push(Redirect(location, status), "never sent")
        client = OpenAICompatibleClient(_config(endpoint.base_url, api_key=KEY, max_retries=2))
        with pytest.raises(BackendUnavailableError) as info:
            _ask(client)
        leaked = [r.headers.get("authorization") for r in elsewhere.requests]
        assert leaked == [] and elsewhere.pending == 1  # nothing, so no Authorization header, arrived there
        assert len(endpoint.requests) == 1 and endpoint.requests[0].headers["authorization"] == f"Bearer {KEY}"
        assert endpoint.pending == 1  # a redirect is not retried either
    assert re.search(rf"after 1 attempt, HTTP {status} .*redirect to {location}, not followed", str(info.value))
    _assert_no_key(str(info.value))


@pytest.mark.parametrize("url", ["http://10.0.0.5:8000/v1", "http://vlm.example.com/v1", "http://128.0.0.1/v1",
                                 "http://localhost.example.com/v1", "http://[2001:db8::1]:8000/v1"])
def test_https_is_required_for_hosts_that_are_not_loopback(url):
    with pytest.raises(ConfigError, match=r"base_url: expected https:// for a host that is not loopback.*"
                                          r"allow_insecure_http=True \(TOGRASP_VLM_ALLOW_INSECURE_HTTP=1\)"):
        VLMConfig(url, "m")
    assert VLMConfig(url, "m", allow_insecure_http=True).base_url == url
    assert VLMConfig(url.replace("http://", "https://"), "m").base_url.startswith("https://")


@pytest.mark.parametrize("url", ["http://localhost:8000/v1", "http://LOCALHOST./v1", "http://127.0.0.1:8000/v1",
                                 "http://127.12.0.9/v1", "http://[::1]:11434/v1", "http://[::ffff:127.0.0.1]/v1"])
def test_http_is_fine_for_loopback_hosts(url):
    assert VLMConfig(url, "m").allow_insecure_http is False


def test_is_loopback_host():
    assert is_loopback_host("localhost") and is_loopback_host("127.255.0.1") and is_loopback_host("[::1]")
    assert not is_loopback_host("my-box.local") and not is_loopback_host("0.0.0.0") and not is_loopback_host("::2")


def test_from_env_reads_the_insecure_http_switch():
    env = {"TOGRASP_VLM_BASE_URL": "http://192.168.1.20:8000/v1", "TOGRASP_VLM_MODEL": "m"}
    with pytest.raises(ConfigError, match="https://"):
        VLMConfig.from_env(env)
    assert VLMConfig.from_env({**env, VLM_INSECURE_HTTP_ENV: "1"}).allow_insecure_http
    assert VLMConfig.from_env(env, allow_insecure_http=True).allow_insecure_http
    with pytest.raises(ConfigError, match=rf"{VLM_INSECURE_HTTP_ENV}: expected 1, true"):
        VLMConfig.from_env({**env, VLM_INSECURE_HTTP_ENV: "maybe"})


def test_a_stalling_server_costs_one_deadline_not_every_retry(openai_server):
    openai_server.push(*[Delay(65.0)] * 12)
    client = OpenAICompatibleClient(_config(openai_server.base_url, api_key=KEY, timeout_s=0.4, deadline_s=1.0,
                                            max_retries=10))
    start = time.perf_counter()
    with pytest.raises(DeadlineExceededError, match=r"the request deadline of 1 s reached after \d attempts") as info:
        _ask(client)
    elapsed = time.perf_counter() - start
    assert 1.0 - 0.05 <= elapsed < 1.0 + MARGIN_S
    assert 2 <= len(openai_server.requests) <= 3  # timed-out attempts were retried within the deadline
    assert isinstance(info.value, BackendUnavailableError) and info.value.scope == "request"
    assert info.value.deadline_s == 1.0 and "Raise VLMConfig.deadline_s (now 1 s)" in str(info.value)
    _assert_no_key(str(info.value))


@pytest.mark.parametrize("whole", [False, True], ids=["body", "status-line-and-headers"])
def test_a_slow_drip_reply_is_cut_at_the_attempt_timeout(openai_server, whole):
    openai_server.push(Drip("a reply that takes 15 s to arrive", interval_s=0.05, whole=whole))
    client = OpenAICompatibleClient(_config(openai_server.base_url, timeout_s=0.5, max_retries=0))
    start = time.perf_counter()
    with pytest.raises(BackendUnavailableError, match=r"timed out after 0.5 s.*Raise timeout_s"):
        _ask(client)
    assert time.perf_counter() - start < 0.5 + MARGIN_S


def test_a_slow_drip_reply_ends_at_the_deadline(openai_server):
    openai_server.push(*[Drip("slow", interval_s=0.05)] * 4)
    client = OpenAICompatibleClient(_config(openai_server.base_url, timeout_s=5.0, deadline_s=1.0, max_retries=3))
    start = time.perf_counter()
    with pytest.raises(DeadlineExceededError, match=r"request deadline of 1 s reached after 1 attempt: no complete "):
        _ask(client)
    assert time.perf_counter() - start < 1.0 + MARGIN_S
    assert len(openai_server.requests) == 1


def test_a_drip_that_ends_in_time_is_read(openai_server):
    openai_server.push(Drip("ok", interval_s=0.0, chunk_bytes=7))
    assert _ask(OpenAICompatibleClient(_config(openai_server.base_url, deadline_s=2.0))).text == "ok"


def test_the_decision_budget_is_shared_by_every_call(openai_server):
    openai_server.push(Delay(30.0), Delay(30.0))
    client = OpenAICompatibleClient(_config(openai_server.base_url, timeout_s=5.0, deadline_s=1.0,
                                            decision_deadline_s=1.5))
    start = time.perf_counter()
    with client.new_decision() as budget:
        assert client.decision is budget and budget.seconds == 1.5
        with pytest.raises(DeadlineExceededError, match="request deadline of 1 s reached"):
            _ask(client)
        with pytest.raises(DeadlineExceededError, match="decision deadline of 1.5 s reached after 1 attempt") as info:
            _ask(client)  # only the decision's last 0.5 s were left
        assert info.value.scope == "decision" and "decision_deadline_s" in str(info.value)
        assert 1.5 - 0.05 <= time.perf_counter() - start < 1.5 + MARGIN_S
        quick = time.perf_counter()
        with pytest.raises(DeadlineExceededError, match="decision deadline of 1.5 s reached after 0 attempts: "
                                                        "before the request was sent"):
            _ask(client)
        assert time.perf_counter() - quick < 0.1 and budget.expired
    assert len(openai_server.requests) == 2 and openai_server.pending == 0
    assert client.decision is None  # the with block ended the decision
    openai_server.push("after the decision")
    assert _ask(client).text == "after the decision"


def test_start_decision_works_for_every_client():
    client = OpenAICompatibleClient(_config("http://127.0.0.1:9/v1", decision_deadline_s=12.0))
    first = start_decision(client)
    assert isinstance(first, DecisionBudget) and client.decision is first and first.seconds == 12.0
    second = start_decision(client)
    assert client.decision is second and second is not first  # each decision starts afresh
    client.end_decision()
    assert client.decision is None
    assert start_decision(None) is None and start_decision(ReplayClient(["x"])) is None
    unlimited = OpenAICompatibleClient(_config("http://127.0.0.1:9/v1", decision_deadline_s=None)).new_decision()
    assert unlimited.seconds is None and unlimited.remaining() == float("inf") and not unlimited.expired


def test_decision_budget_follows_its_clock():
    now = [100.0]
    budget = DecisionBudget(2.0, clock=lambda: now[0])
    assert budget.remaining() == 2.0 and budget.ends_at == 102.0 and not budget.expired
    now[0] = 102.5
    assert budget.expired and budget.elapsed() == 2.5 and "2 s" in repr(budget)
    with pytest.raises(InputError, match="seconds"):
        DecisionBudget(0.0)


def test_a_deadline_becomes_the_recorded_fallback_of_the_critic_and_the_parser(openai_server):
    openai_server.push(*[Delay(30.0)] * 2)
    client = OpenAICompatibleClient(_config(openai_server.base_url, timeout_s=5.0, deadline_s=0.5, max_retries=3))
    descriptors = _descriptors()
    start = time.perf_counter()
    result = vlm_critic(client, "Pour water from the mug.", None, descriptors,
                        [{"id": d.id, "score": d.score} for d in descriptors], None)
    assert time.perf_counter() - start < 0.5 + MARGIN_S
    assert result.decision.source == "fallback:best-score" and result.decision.selected_id == 1
    assert "critic call failed" in result.problems[0] and "deadline of 0.5 s reached" in result.problems[0]
    assert "deadline of 0.5 s reached" in result.decision.fallback_reason and result.raw_replies == ()
    step = vlm_parse(client, "Pour water from the kettle.")
    assert step.result.source == "rule" and step.result.grasp_parts == ("handle",)
    assert "task_parse call failed" in step.fallback_reason and "deadline of 0.5 s reached" in step.fallback_reason
    assert step.fallback_reason.endswith("the rule parser answered") and step.raw_replies == ()


@pytest.mark.parametrize(("headers", "expected"), [
    ({"Retry-After": "1"}, 1.0), ({"Retry-After": " 0.25 "}, 0.25), ({"retry-after-ms": "400"}, 0.4)])
def test_retry_after_in_seconds_is_honoured(openai_server, headers, expected):
    openai_server.push((429, b'{"error": {"message": "Rate limit reached"}}', headers), REPLY)
    sleeps: list[float] = []
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=1, retry_backoff_s=0.0),
                                    sleep=sleeps.append)
    assert _ask(client).attempts == 2
    assert sleeps == [pytest.approx(expected)]


def test_retry_after_as_an_http_date_is_honoured(openai_server):
    when = email.utils.formatdate(time.time() + 3.0, usegmt=True)
    openai_server.push((503, b"busy", {"Retry-After": when}), REPLY)
    sleeps: list[float] = []
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=1, retry_backoff_s=10.0),
                                    sleep=sleeps.append)
    assert _ask(client).text == REPLY
    assert len(sleeps) == 1 and 1.0 < sleeps[0] <= 3.0


def test_retry_after_is_really_waited_for(openai_server):
    openai_server.push((429, b"slow down", {"Retry-After": "0.3"}), REPLY)
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=1, deadline_s=2.0))
    start = time.perf_counter()
    assert _ask(client).attempts == 2
    assert 0.3 <= time.perf_counter() - start < 0.3 + MARGIN_S


def test_a_retry_after_past_the_deadline_gives_up_at_once_saying_why(openai_server):
    openai_server.push((429, b'{"error": {"message": "Rate limit reached"}}', {"Retry-After": "120"}), REPLY)
    sleeps: list[float] = []
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=3, deadline_s=2.0),
                                    sleep=sleeps.append)
    start = time.perf_counter()
    with pytest.raises(DeadlineExceededError, match=r"request deadline of 2 s would pass after 1 attempt: the server "
                                                    r"asks to wait 120 s \(Retry-After\), more than the .* s left; "
                                                    r"last problem: HTTP 429 .*Rate limit reached"):
        _ask(client)
    assert time.perf_counter() - start < 0.5 and sleeps == [] and openai_server.pending == 1


def test_a_backoff_past_the_deadline_gives_up_at_once(openai_server):
    openai_server.push((500, b"boom"), REPLY)
    sleeps: list[float] = []
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_retries=2, retry_backoff_s=5.0,
                                            deadline_s=1.0), sleep=sleeps.append)
    with pytest.raises(DeadlineExceededError, match=r"the next retry is due in 5 s, more than the"):
        _ask(client)
    assert sleeps == [] and len(openai_server.requests) == 1


def _huge_body(n_bytes: int = 5_000_000) -> bytes:
    return json.dumps(chat_completion("x" * n_bytes, "m")).encode()


def test_a_huge_reply_is_cut_and_hashed(openai_server):
    body = _huge_body()
    openai_server.push((200, body))
    client = OpenAICompatibleClient(_config(openai_server.base_url, api_key=KEY))
    with pytest.raises(ReplyTooLargeError, match=r"expected at most max_reply_bytes=1048576 bytes, got more "
                                                 rf"\(Content-Length {len(body)}\); cut after 1048577 bytes") as info:
        _ask(client)
    error = info.value
    assert isinstance(error, ModelReplyError) and error.bytes_read == (1 << 20) + 1
    assert error.sha256 == hashlib.sha256(body[:error.bytes_read]).hexdigest()
    assert error.record_text.startswith(f"[truncated reply: longer than max_reply_bytes=1048576 (Content-Length "
                                        f"{len(body)}); 1048577 bytes read, sha256 {error.sha256}; the first 65536 "
                                        "bytes follow]\n" + body[:100].decode())
    assert len(error.record_text) < 66_000


def test_a_reply_at_the_limit_is_read_and_one_byte_more_is_not(openai_server):
    def body(content: str) -> bytes:
        return json.dumps({"model": "m", "choices": [{"message": {"content": content}}]}).encode()

    base = len(body(""))
    exact = body("y" * (4096 - base))
    assert len(exact) == 4096
    openai_server.push((200, exact), (200, exact.replace(b'"y', b'"yy', 1)))
    client = OpenAICompatibleClient(_config(openai_server.base_url, max_reply_bytes=4096))
    assert _ask(client).text == "y" * (4096 - base)
    with pytest.raises(ReplyTooLargeError, match="cut after 4097 bytes"):
        _ask(client)


def test_a_huge_reply_keeps_the_record_small_and_falls_back(openai_server):
    openai_server.push((200, _huge_body()), (200, _huge_body()))
    client = OpenAICompatibleClient(_config(openai_server.base_url))
    descriptors = _descriptors()
    result = vlm_critic(client, "Pour water from the mug.", None, descriptors,
                        [{"id": d.id, "score": d.score} for d in descriptors], None)
    assert result.decision.source == "fallback:best-score" and "max_reply_bytes=1048576" in result.problems[0]
    (kept,) = result.raw_replies
    assert kept.startswith("[truncated reply") and "sha256 " in kept
    assert len(json.dumps(to_jsonable(result))) < 1_000_000
    step = vlm_parse(client, "Pour water from the kettle.")
    assert step.result.source == "rule" and "max_reply_bytes" in step.fallback_reason
    assert step.raw_replies[0].startswith("[truncated reply") and len(json.dumps(to_jsonable(step))) < 1_000_000
    assert not any("not JSON" in p for p in step.problems)  # the cut reply is recorded, not parsed


def test_a_huge_error_body_is_only_excerpted(openai_server):
    openai_server.push((500, b"E" * 3_000_000))
    with pytest.raises(BackendUnavailableError, match=r"HTTP 500 .*: E+\.\.\.") as info:
        _ask(OpenAICompatibleClient(_config(openai_server.base_url)))
    assert len(str(info.value)) < 1000


@pytest.mark.parametrize(("status", "body", "expected"), [
    (400, {"error": {"type": "invalid_request_error", "param": "response_format", "code": "invalid_schema",
                     "message": "Invalid schema for response_format 'grasp_critic': 'additionalProperties' is "
                                "required to be supplied and to be false."}},
     "HTTP 400 Bad Request: Invalid schema for response_format 'grasp_critic': 'additionalProperties' is required"),
    (401, {"error": {"type": "invalid_request_error", "param": None, "code": "invalid_api_key",
                     "message": f"Incorrect API key provided: {KEY}. You can find your API key at "
                                "https://platform.openai.com/account/api-keys."}},
     "HTTP 401 Unauthorized: Incorrect API key provided: <redacted>. You can find your API key"),
    (404, {"object": "error", "type": "NotFoundError", "param": None, "code": 404,
           "message": "The model `qwen2.5-vl-7b` does not exist."},
     "HTTP 404 Not Found: The model `qwen2.5-vl-7b` does not exist."),
    (404, {"error": 'model "qwen2.5-vl-7b" not found, try pulling it first'},
     'HTTP 404 Not Found: model "qwen2.5-vl-7b" not found, try pulling it first'),
    (422, {"detail": [{"type": "missing", "loc": ["body", "messages"], "msg": "Field required"}]},
     'HTTP 422 Unprocessable Entity: [{"type": "missing", "loc": ["body", "messages"], "msg": "Field required"}]'),
])
def test_client_errors_quote_the_servers_own_message(openai_server, status, body, expected):
    openai_server.push((status, json.dumps(body).encode()))
    with pytest.raises(BackendUnavailableError) as info:
        _ask(OpenAICompatibleClient(_config(openai_server.base_url, api_key=KEY)))
    message = str(info.value)
    assert expected in message and "invalid_request_error" not in message
    _assert_no_key(message)


def test_a_remote_http_endpoint_goes_through_the_proxy(openai_server, monkeypatch):
    monkeypatch.setenv("http_proxy", f"http://tester:p%40ss@127.0.0.1:{openai_server.port}")
    monkeypatch.delenv("no_proxy", raising=False)
    monkeypatch.delenv("NO_PROXY", raising=False)
    client = OpenAICompatibleClient(_config("http://vlm.example.test:8000/v1", allow_insecure_http=True))
    with pytest.raises(BackendUnavailableError, match="HTTP 404"):  # the fake proxy serves only its own path
        _ask(client)
    (request,) = openai_server.requests
    assert request.path == "http://vlm.example.test:8000/v1/chat/completions"
    assert request.headers["host"] == "vlm.example.test:8000"
    assert request.headers["proxy-authorization"] == "Basic " + base64.b64encode(b"tester:p@ss").decode()


def test_a_loopback_endpoint_never_uses_the_proxy(openai_server, monkeypatch):
    monkeypatch.setenv("http_proxy", f"http://127.0.0.1:{_free_port()}")
    openai_server.push("direct")
    assert _ask(OpenAICompatibleClient(_config(openai_server.base_url))).text == "direct"


# ---------------------------------------------------------------------------- found by the fuzz suite (bench fuzz)


@pytest.mark.parametrize("body", [b"[" * 100000 + b"]" * 100000, b'{"choices": ' + b"9" * 5000 + b"}"])
def test_an_unreadable_chat_completion_body_is_a_model_reply_error(openai_server, body):
    openai_server.push((200, body), (500, body))
    client = OpenAICompatibleClient(VLMConfig(openai_server.base_url, "m", max_retries=0))
    with pytest.raises(ModelReplyError, match="chat.completion JSON object"):
        client.chat([{"role": "user", "content": "hi"}])
    with pytest.raises(BackendUnavailableError, match="HTTP 500"):  # the error body is quoted, not parsed
        client.chat([{"role": "user", "content": "hi"}])
