"""The correction page: driven in a real headless Chromium (Debian's chromium + chromedriver, via Selenium), and
attacked over loopback HTTP (cross-site posts, DNS rebinding, oversized and malformed bodies, slow clients, floods)."""

from __future__ import annotations

import http.client
import re
import shutil
import socket
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

from tograsp.cli import main  # noqa: E402
from tograsp.core.errors import FileFormatError, InputError  # noqa: E402
from tograsp.hitl_web import CONTENT_SECURITY_POLICY, CorrectionServer  # noqa: E402
from tograsp.memory.embedders import ColourShapeImageEmbedder, HashingTextEmbedder  # noqa: E402
from tograsp.memory.store import ExperienceStore  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions
    from selenium.webdriver.support.ui import WebDriverWait
except ImportError:  # the HTTP tests below run without it
    webdriver = None  # type: ignore[assignment]
needs_chromium = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER and webdriver is not None),
                                    reason="needs selenium, Debian's chromium and chromium-driver (.ci/run installs "
                                           "them)")


@pytest.fixture(autouse=True)
def _no_proxy(monkeypatch):
    for name in ("http_proxy", "HTTP_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("run")
    assert main(["demo", "--task", "sweep_with_hammer_head", "--seed", "100", "--out", str(folder)]) == 0
    return folder


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tmp_path_factory.mktemp("chromium-profile")
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-quic", f"--user-data-dir={profile}", "--window-size=1100,1400"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    yield driver
    driver.quit()


@needs_chromium
def test_a_person_ticks_the_head_and_the_experience_is_stored(run_dir, browser, tmp_path):
    db = tmp_path / "memory.db"
    with CorrectionServer(run_dir, db, HashingTextEmbedder(), ColourShapeImageEmbedder()) as server:
        browser.get(server.url)
        assert "Sweep the crumbs" in browser.find_element(By.ID, "instruction").text
        image = browser.find_element(By.ID, "parts")
        assert browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth", image) == 640
        labels = {box.get_attribute("value"): box.find_element(By.XPATH, "..").text
                  for box in browser.find_elements(By.NAME, "part")}
        head = next(value for value, text in labels.items() if "wide" in text)
        browser.save_screenshot(str(tmp_path / "page.png"))
        browser.find_element(By.ID, f"part-{head}").click()
        browser.find_element(By.ID, "reason").send_keys("the head gives the largest contact area")
        browser.find_element(By.ID, "submit").click()
        stored = WebDriverWait(browser, 20).until(expected_conditions.presence_of_element_located((By.ID, "stored")))
        assert "grasp the 'wide" in stored.text
        # a submission without a ticked part is refused with a message, and stores nothing
        browser.get(server.url)
        browser.find_element(By.ID, "reason").send_keys("forgot to tick")
        browser.find_element(By.ID, "submit").click()
        error = WebDriverWait(browser, 20).until(expected_conditions.presence_of_element_located((By.ID, "error")))
        assert "at least one ticked candidate" in error.text
    assert (tmp_path / "page.png").stat().st_size > 10_000
    with ExperienceStore(db) as store:
        (experience,) = store.all()
        assert experience.part_cue.startswith("wide") and experience.reasoning.startswith("the head")
        assert store.image_path(experience.experience_id) is not None


@pytest.fixture(scope="module")
def clutter_run(tmp_path_factory):
    """A run in clutter (its scene saved) and the object candidate that is the mug, by the simulator's truth."""
    from dataclasses import replace

    import numpy as np

    from tograsp.io.scene import save_scene
    from tograsp.outputs import write_selection
    from tograsp.pipeline import PipelineConfig, select_grasp
    from tograsp.sim.world import SceneConfig, SimWorld

    with SimWorld.from_seed(1, "mug", scene=SceneConfig(family="mug", clutter=True)) as world:
        rendered = world.render("angled")
    observation = rendered.observation
    config = PipelineConfig(semantic_isolation=True, critic=True)
    selection = select_grasp(observation, "Pour water from the mug.",
                             replace(config, reachability=replace(config.reachability,
                                                                  base_frame=observation.base_frame)))
    folder = tmp_path_factory.mktemp("clutter-run")
    write_selection(folder, selection)
    save_scene(folder / "scene.npz", observation, rendered.ground_truth)
    assert selection.objects is not None and len(selection.objects) >= 3
    truth = rendered.ground_truth.instance_mask == 1
    mug = int(np.argmax([(m & truth).sum() / m.sum() for m in selection.objects.masks])) + 1
    return folder, mug


@needs_chromium
def test_a_person_says_which_object_is_the_mug_and_the_object_is_stored(clutter_run, browser, tmp_path):
    run, mug = clutter_run
    db = tmp_path / "memory.db"
    with CorrectionServer(run, db, HashingTextEmbedder(), ColourShapeImageEmbedder()) as server:
        browser.get(server.url)
        image = browser.find_element(By.ID, "objects")
        assert browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth", image) == 640
        assert len(browser.find_elements(By.NAME, "object")) >= 3
        assert browser.find_element(By.ID, "name").get_attribute("value") == "mug"  # what the instruction named
        browser.save_screenshot(str(tmp_path / "objects-page.png"))
        browser.find_element(By.ID, f"object-{mug}").click()
        browser.find_element(By.ID, "object-reason").send_keys("the blue one with the handle")
        browser.find_element(By.ID, "submit-object").click()
        stored = WebDriverWait(browser, 20).until(expected_conditions.presence_of_element_located((By.ID, "stored")))
        assert f"object {mug} is the 'mug'" in stored.text
    with ExperienceStore(db) as store:
        (experience,) = store.all()
        assert (experience.part_role, experience.target_object) == ("object", "mug")
        assert experience.reasoning == "the blue one with the handle"
        assert store.image_path(experience.experience_id) is not None


def test_an_object_correction_without_an_object_name_or_reason_is_refused(clutter_run, tmp_path):
    from http import HTTPStatus

    run, mug = clutter_run
    db = tmp_path / "m.db"
    with _server(run, db) as server:
        for form, why in (({"object": ["x"], "name": ["mug"], "reason": ["r"]}, "one object candidate number"),
                          ({"object": [str(mug)], "name": [" "], "reason": ["r"]}, "what the object is"),
                          ({"object": [str(mug)], "name": ["mug"], "reason": [""]}, "a few words on why"),
                          ({"object": ["99"], "name": ["mug"], "reason": ["r"]}, "candidate_id: expected one of")):
            status, page = server.submit(form)
            assert status == HTTPStatus.BAD_REQUEST and why in page
        status, _, body = _get(server, "/objects.png")
        assert status == 200 and body.startswith("\ufffdPNG")
    with ExperienceStore(db) as store:
        assert len(store) == 0


@needs_chromium
def test_a_page_on_another_origin_cannot_store_through_the_browser(run_dir, browser, tmp_path):
    import http.server

    db = tmp_path / "memory.db"
    with CorrectionServer(run_dir, db, HashingTextEmbedder(), ColourShapeImageEmbedder()) as server:
        evil = (f'<!doctype html><form id="f" method="post" action="http://127.0.0.1:{server.port}/correct">'
                '<input name="part" value="1"><input name="reason" value="poisoned"><input name="csrf" value="x">'
                '</form><script>document.getElementById("f").submit()</script>').encode()

        class Attacker(http.server.BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.send_header("Content-Length", str(len(evil)))
                self.end_headers()
                self.wfile.write(evil)

            def log_message(self, *args):
                pass

        attacker = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Attacker)
        threading.Thread(target=attacker.serve_forever, daemon=True).start()
        try:
            browser.get(f"http://127.0.0.1:{attacker.server_address[1]}/")  # submits itself to the correction page
            error = WebDriverWait(browser, 20).until(expected_conditions.presence_of_element_located((By.ID, "error")))
            assert "Origin: expected" in error.text
        finally:
            attacker.shutdown()
            attacker.server_close()
    assert _stored(db) == 0


def test_the_page_escapes_text_and_serves_nothing_else(run_dir, tmp_path):
    with CorrectionServer(run_dir, tmp_path / "m.db", HashingTextEmbedder(), ColourShapeImageEmbedder()) as server:
        assert "<script" not in server.message_page("x", "<script>alert(1)</script>", "error")
        with pytest.raises(urllib.error.HTTPError) as missing:
            urllib.request.urlopen(server.url + "secrets.txt", timeout=5)
        assert missing.value.code == 404


# -- the HTTP side: what reaches the memory, and what the server survives (loopback only)

def _server(run_dir, db, **options) -> CorrectionServer:
    return CorrectionServer(run_dir, db, HashingTextEmbedder(), ColourShapeImageEmbedder(), **options)


def _get(server: CorrectionServer, path: str = "/", headers: dict[str, str] | None = None):
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    try:
        connection.request("GET", path, headers=headers or {})
        response = connection.getresponse()
        return response.status, dict(response.getheaders()), response.read().decode("utf-8", "replace")
    finally:
        connection.close()


def _form(server: CorrectionServer, path: str = "/") -> dict[str, str]:
    """A valid submission: the page's CSRF token, its first part candidate, a reason."""
    status, _, page = _get(server, path)
    assert status == 200
    token = re.search(r'name="csrf" value="([^"]+)"', page)
    part = re.search(r'name="part" value="(\d+)"', page)
    assert part
    return {"csrf": token.group(1) if token else "", "part": part.group(1), "role": "grasp",
            "reason": "the head sweeps"}


def _post(server: CorrectionServer, body: dict[str, str] | str | bytes, path: str = "/correct",
          **headers: str | None) -> tuple[int, str]:
    """POST from the page's own origin, unless ``headers`` say otherwise (None drops a header)."""
    data = body if isinstance(body, (str, bytes)) else urllib.parse.urlencode(body)
    sent = {"Content-Type": "application/x-www-form-urlencoded", "Origin": f"http://127.0.0.1:{server.port}"}
    sent.update({name.replace("_", "-"): value for name, value in headers.items()})
    payload = data.encode() if isinstance(data, str) else data
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    try:
        connection.putrequest("POST", path, skip_host="Host" in sent, skip_accept_encoding=True)
        for name, value in {**sent, "Content-Length": str(len(payload))}.items():
            if value is not None:
                connection.putheader(name, value)
        connection.endheaders(payload)
        response = connection.getresponse()
        return response.status, response.read().decode()
    finally:
        connection.close()


def _raw(server: CorrectionServer, data: bytes, wait_s: float = 10.0) -> bytes:
    """Send bytes as they are; everything the server answers until it closes (or ``wait_s`` passes)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=wait_s) as sock:
        sock.sendall(data)
        chunks = []
        try:
            while chunk := sock.recv(65536):
                chunks.append(chunk)
        except TimeoutError:
            pass
    return b"".join(chunks)


def _status(answer: bytes) -> int:
    match = re.match(rb"HTTP/1\.[01] (\d{3}) ", answer)
    assert match, answer[:200]
    return int(match.group(1))


def _stored(db: Path) -> int:
    with ExperienceStore(db) as store:
        return len(store)


def test_every_answer_forbids_framing_sniffing_and_foreign_resources(run_dir, tmp_path):
    with _server(run_dir, tmp_path / "m.db") as server:
        for path in ("/", "/parts.png", "/nothing-here"):
            status, headers, _ = _get(server, path)
            assert status == (404 if path == "/nothing-here" else 200)
            assert headers["Content-Security-Policy"] == CONTENT_SECURITY_POLICY
            assert "frame-ancestors 'none'" in CONTENT_SECURITY_POLICY and "default-src 'none'" in headers[
                "Content-Security-Policy"]
            assert headers["X-Frame-Options"] == "DENY" and headers["X-Content-Type-Options"] == "nosniff"
            assert headers["Cache-Control"] == "no-store" and "Python" not in headers["Server"]
        refused = _raw(server, b"BREW /pot HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")  # the standard library's own error
        assert _status(refused) == 501 and b"X-Frame-Options: DENY" in refused


@pytest.mark.parametrize("change", [
    {"Origin": "http://attacker.example"},
    {"Origin": "null"},
    {"Origin": "http://127.0.0.1:1"},  # another server on this machine
    {"Origin": "https://127.0.0.1:{port}"},
    {"Host": "attacker.example:{port}"},  # DNS rebinding: the attacker's name, resolving to loopback
    {"Host": "127.0.0.1:1"},
    {"Host": None},
    {"Content-Type": "text/plain"},
    {"Content-Type": "multipart/form-data; boundary=x"},
    {"Content-Type": None},
    {"csrf": None},
    {"csrf": "tampered"},
    {"csrf": ""},
], ids=lambda change: "-".join(f"{k}={v}" for k, v in change.items()))
def test_a_request_not_from_the_page_is_refused_and_stores_nothing(run_dir, tmp_path, change):
    db = tmp_path / "m.db"
    with _server(run_dir, db) as server:
        form = _form(server)
        headers: dict[str, str | None] = {}
        for name, value in change.items():
            value = value.format(port=server.port) if value else value
            if name == "csrf":
                if value is None:
                    del form["csrf"]
                elif value == "tampered":
                    form["csrf"] = form["csrf"][:-1] + ("0" if form["csrf"][-1] != "0" else "1")
                else:
                    form["csrf"] = value
            else:
                headers[name] = value
        status, page = _post(server, form if headers.get("Content-Type", "") != "text/plain"
                             else "\n".join(f"{k}={v}" for k, v in form.items()), **headers)
        assert status == 403, page
        assert "id='error'" in page
        assert _stored(db) == 0
        assert _post(server, _form(server))[0] == 200  # the same form from the page itself is stored
        assert _stored(db) == 1


def test_a_foreign_host_cannot_read_the_page_either(run_dir, tmp_path):
    with _server(run_dir, tmp_path / "m.db") as server:
        for host in ("attacker.example:{port}", "localhost.attacker.example:{port}", "[::2]:{port}", "127.0.0.1:x"):
            status, _, page = _get(server, "/", {"Host": host.format(port=server.port)})
            assert status == 403 and 'name="csrf"' not in page
        for host in ("localhost:{port}", "LOCALHOST:{port}", "127.0.0.1:{port}", "[::1]:{port}"):
            assert _get(server, "/", {"Host": host.format(port=server.port)})[0] == 200


def test_csrf_tokens_are_per_page_and_expire(run_dir, tmp_path, monkeypatch):
    import tograsp.hitl_web as module

    with _server(run_dir, tmp_path / "m.db", csrf_ttl_s=60) as server:
        first, second = _form(server)["csrf"], _form(server)["csrf"]
        assert first != second and server._csrf_ok(first) and server._csrf_ok(second)
        real = time.time
        monkeypatch.setattr(module.time, "time", lambda: real() + 3600)
        assert not server._csrf_ok(first)
    with _server(run_dir, tmp_path / "m.db") as other:
        assert not other._csrf_ok(second)  # signed by another server's secret


def test_a_body_over_the_limit_is_refused_with_413_before_it_is_read(run_dir, tmp_path):
    db = tmp_path / "m.db"
    with _server(run_dir, db, max_body_bytes=64 * 1024) as server:
        form = _form(server)
        form["reason"] = "x" * (64 * 1024)
        status, page = _post(server, form)  # the whole body is sent: the answer still arrives (no reset)
        assert status == 413 and "at most 65536 bytes" in page
        started = time.monotonic()
        answer = _raw(server, (f"POST /correct HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: "
                               f"application/x-www-form-urlencoded\r\nContent-Length: {1 << 30}\r\n\r\n").encode())
        assert _status(answer) == 413 and time.monotonic() - started < 5  # not waiting for a gigabyte
        assert _stored(db) == 0


@pytest.mark.parametrize("length, expected", [("abc", 400), ("-5", 400), ("1e3", 400), ("+12", 400),
                                               ("12, 13", 400), (None, 411)])
def test_a_malformed_content_length_is_answered(run_dir, tmp_path, length, expected):
    with _server(run_dir, tmp_path / "m.db") as server:
        header = "" if length is None else f"Content-Length: {length}\r\n"
        answer = _raw(server, (f"POST /correct HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: "
                               f"application/x-www-form-urlencoded\r\n{header}\r\npart=1").encode())
        assert _status(answer) == expected and b"Content-Length: expected" in answer
        two = _raw(server, (f"POST /correct HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: "
                            f"application/x-www-form-urlencoded\r\nContent-Length: 5\r\nContent-Length: 6\r\n\r\n"
                            f"part=1").encode())
        chunked = _raw(server, (f"POST /correct HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: "
                                f"application/x-www-form-urlencoded\r\nTransfer-Encoding: chunked\r\n\r\n"
                                f"6\r\npart=1\r\n0\r\n\r\n").encode())
        assert _status(two) == 400 and _status(chunked) == 400
        assert _get(server)[0] == 200  # the server is still serving


def test_slow_clients_time_out_and_do_not_block_other_requests(run_dir, tmp_path):
    timeout = 1.5
    with _server(run_dir, tmp_path / "m.db", request_timeout_s=timeout, max_workers=2) as server:
        def slow_post() -> socket.socket:
            sock = socket.create_connection(("127.0.0.1", server.port), timeout=10)
            sock.sendall((f"POST /correct HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\nContent-Type: "
                          f"application/x-www-form-urlencoded\r\nContent-Length: 1000\r\n\r\npart=1").encode())
            return sock

        threads = threading.active_count()
        started = time.monotonic()
        first = slow_post()  # a short body with a large length
        time.sleep(0.2)
        assert _get(server)[0] == 200 and time.monotonic() - started < 1.0  # a second request is served at once
        second = slow_post()  # now every worker is held ...
        assert _get(server)[0] == 200  # ... until the first times out
        assert time.monotonic() - started < timeout + 2.0
        for sock in (first, second):
            answer = b"".join(iter(lambda s=sock: s.recv(65536), b""))
            sock.close()
            assert _status(answer) == 408 and b"expected 1000 bytes within 1.5 s, got 6 bytes" in answer
        # headers dripped a line at a time, each line well within the per-read timeout, are cut off all the same
        drip = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        drip.sendall(f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n".encode())
        started, closed = time.monotonic(), False
        while time.monotonic() - started < timeout + 3.0 and not closed:
            try:
                drip.sendall(b"X-Slow: 1\r\n")
                time.sleep(0.25)
            except OSError:
                closed = True
        drip.close()
        assert closed and time.monotonic() - started < timeout + 3.0
        # idle connections cost no thread, and are closed
        idle = [socket.create_connection(("127.0.0.1", server.port), timeout=10) for _ in range(20)]
        time.sleep(0.3)
        assert threading.active_count() <= threads
        started = time.monotonic()
        assert _get(server)[0] == 200
        for sock in idle:
            assert sock.recv(65536) == b""
            sock.close()
        assert time.monotonic() - started < 2 * timeout + 20 * 0.25 + 2.0


def test_200_concurrent_posts_all_get_an_answer(run_dir, tmp_path):
    db = tmp_path / "m.db"
    count = 200
    with _server(run_dir, db) as server:
        forms = [_form(server) for _ in range(count)]
        gate = threading.Barrier(count, timeout=30)

        def submit(form: dict[str, str]) -> int | str:
            gate.wait()
            try:
                return _post(server, form)[0]
            except (OSError, http.client.HTTPException) as exc:  # a reset or a refused connection
                return f"{type(exc).__name__}: {exc}"

        started = time.monotonic()
        with ThreadPoolExecutor(count) as pool:
            answers = list(pool.map(submit, forms))
        elapsed = time.monotonic() - started
    assert answers == [200] * count, sorted({str(a) for a in answers})
    assert _stored(db) == count and elapsed < 120


def test_beyond_the_waiting_queue_a_connection_gets_503_not_a_reset(run_dir, tmp_path):
    with _server(run_dir, tmp_path / "m.db", request_timeout_s=2.0, max_workers=1, max_pending=1) as server:
        held = socket.create_connection(("127.0.0.1", server.port), timeout=10)  # the only worker waits on it
        time.sleep(0.3)
        waiting = socket.create_connection(("127.0.0.1", server.port), timeout=10)  # the only place in the queue
        time.sleep(0.3)
        answer = _raw(server, f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n\r\n".encode())
        assert _status(answer) == 503 and b"Retry-After: 2" in answer and b"X-Frame-Options: DENY" in answer
        held.close()
        waiting.close()
        deadline = time.monotonic() + 5
        while _get(server)[0] != 200:  # served again once the worker is free
            assert time.monotonic() < deadline
            time.sleep(0.1)


def test_remote_serving_needs_allow_remote_and_then_the_access_token(run_dir, tmp_path):
    db = tmp_path / "m.db"
    for host in ("0.0.0.0", "example.org", "::"):  # refused before anything is bound
        with pytest.raises(InputError, match=r"host: expected a loopback address .* allow_remote=True"):
            _server(run_dir, db, host=host)
    with _server(run_dir, db, allow_remote=True) as server:  # loopback here, but with the remote rules
        token = server.access_token
        assert token and len(token) >= 32 and server.url.endswith(f"/?token={token}")
        for path in ("/", "/parts.png", "/?token=wrong"):
            status, _, page = _get(server, path)
            assert status == 403 and token not in page  # a refusal does not hand out the token
        form = _form(server, f"/?token={token}")
        status, _, page = _get(server, f"/?token={token}")
        assert f'action="/correct?token={token}"' in page and f'src="/parts.png?token={token}"' in page
        assert _get(server, f"/parts.png?token={token}")[0] == 200
        assert _post(server, form)[0] == 403  # the token belongs in the URL of the POST as well
        assert _post(server, form, path=f"/correct?token={token}")[0] == 200
    assert _stored(db) == 1


def test_ipv6_loopback_is_served(run_dir, tmp_path):
    try:
        server = _server(run_dir, tmp_path / "m.db", host="::1")
    except OSError:
        pytest.skip("no IPv6 loopback here")
    with server:
        assert server.url.startswith("http://[::1]:")
        with urllib.request.urlopen(server.url, timeout=10) as answer:
            assert answer.status == 200 and 'name="csrf"' in answer.read().decode()


def test_a_bad_store_path_fails_when_the_server_starts(run_dir, tmp_path):
    with pytest.raises(InputError, match="got a folder"):
        _server(run_dir, tmp_path)
    (tmp_path / "notes.db").write_text("not a database\n" * 20)
    with pytest.raises(FileFormatError, match="a SQLite database written by tograsp"):
        _server(run_dir, tmp_path / "notes.db")
    for name, value in (("max_body_bytes", 0), ("request_timeout_s", -1), ("max_workers", 0)):
        with pytest.raises(InputError, match=f"{name}: expected a number > 0"):
            _server(run_dir, tmp_path / "m.db", **{name: value})


def test_a_failure_while_storing_is_answered_with_500(run_dir, tmp_path, monkeypatch):
    with _server(run_dir, tmp_path / "m.db") as server:
        def broken(form):
            raise RuntimeError("a bug below the page")

        monkeypatch.setattr(server, "submit", broken)
        status, page = _post(server, _form(server))
        assert status == 500 and "its log has the details" in page
        assert _get(server)[0] == 200
