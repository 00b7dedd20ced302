"""The OpenAI-compatible VLM client against a real local HTTP server, the replay client and the config."""

from __future__ import annotations

import base64
import io
import json
import logging
import socket
import time

import numpy as np
import pytest
from PIL import Image

from tests.reasoning.openai_server import Delay, FakeOpenAIServer
from tograsp import diagnostics
from tograsp.core.errors import BackendUnavailableError, ConfigError, InputError, ModelReplyError
from tograsp.core.serialization import to_jsonable
from tograsp.reasoning.critic_reply import critic_json_schema
from tograsp.reasoning.vlm_client import (
    OPENAI_BASE_URL,
    VLM_ENV,
    ChatClient,
    ChatReply,
    OpenAICompatibleClient,
    ReplayClient,
    VLMConfig,
    image_part,
    text_part,
)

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
    assert VLMConfig.from_env({"TOGRASP_VLM_BASE_URL": "http://h/v1", "TOGRASP_VLM_MODEL": "m"}).api_key is None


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
