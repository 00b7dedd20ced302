"""The correction page, driven in a real headless Chromium (Debian's chromium + chromedriver, via Selenium)."""

from __future__ import annotations

import shutil
import urllib.request
from pathlib import Path

import pytest

pytest.importorskip("mujoco")
webdriver = pytest.importorskip("selenium.webdriver")

from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support import expected_conditions  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

from tograsp.cli import main  # noqa: E402
from tograsp.hitl_web import CorrectionServer  # noqa: E402
from tograsp.memory.embedders import ColourShapeImageEmbedder, HashingTextEmbedder  # noqa: E402
from tograsp.memory.store import ExperienceStore  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER),
                                reason="needs Debian's chromium and chromium-driver (.ci/run installs them)")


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


def test_a_person_ticks_the_head_and_the_experience_is_stored(run_dir, browser, tmp_path, monkeypatch):
    for name in ("http_proxy", "HTTP_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(name, raising=False)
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


def test_the_page_escapes_text_and_serves_nothing_else(run_dir, tmp_path):
    with CorrectionServer(run_dir, tmp_path / "m.db", HashingTextEmbedder(), ColourShapeImageEmbedder()) as server:
        assert "<script" not in server.message_page("x", "<script>alert(1)</script>", "error")
        with pytest.raises(urllib.error.HTTPError) as missing:
            urllib.request.urlopen(server.url + "secrets.txt", timeout=5)
        assert missing.value.code == 404
