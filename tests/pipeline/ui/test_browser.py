"""The web view in a real headless browser (Debian's chromium driven by selenium).

Skipped where chromium and chromedriver are not installed, except under CI
(``CI=true``), where ``.ci/run`` installs them and a skip would hide a failure.
"""

from __future__ import annotations

import os
import shutil

import pytest

pytestmark = pytest.mark.slow  # a real browser: the fast subset leaves it out

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
if not (CHROMIUM and DRIVER):
    if os.environ.get("CI"):
        raise RuntimeError("CI needs chromium and chromedriver for the browser tests (.ci/run installs them)")
    pytest.skip("chromium/chromedriver not installed (apt-get install chromium chromium-driver)",
                allow_module_level=True)

webdriver = pytest.importorskip("selenium.webdriver")
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402

STAGES = ("runs", "logs", "features", "terms", "model", "report")


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--disable-quic",
                 "--no-first-run", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--window-size=1400,1000",
                 f"--user-data-dir={tmp_path_factory.mktemp('chromium')}"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


def test_dag_shows_every_stage_and_a_click_opens_its_page(server, browser, tmp_path):
    browser.get(server + "/")
    nodes = browser.find_elements(By.CSS_SELECTOR, "svg.dag a.node")
    assert sorted(n.get_attribute("data-stage") for n in nodes) == sorted(STAGES)
    for n in nodes:  # drawn, not only listed: every node has a box of its own on the page
        rect = n.find_element(By.TAG_NAME, "rect")
        assert rect.size["width"] > 100 and rect.size["height"] > 30
    boxes = {(r.location["x"], r.location["y"]) for r in browser.find_elements(By.CSS_SELECTOR, "svg.dag rect")}
    assert len(boxes) == len(STAGES)
    shot = tmp_path / "pipeline.png"
    assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
    next(n for n in nodes if n.get_attribute("data-stage") == "model").find_element(By.TAG_NAME, "rect").click()
    _wait_for_url(browser, "/p/uitest/stage/model")
    assert browser.find_element(By.TAG_NAME, "h1").text.startswith("model")
    assert "v(n) = 0.100 + 0.025*d(n)" in browser.find_element(By.TAG_NAME, "main").text


def test_figures_load_and_runs_compare(server, browser):
    browser.get(server + "/p/uitest/stage/runs")
    img = browser.find_element(By.CSS_SELECTOR, "img.figure")
    assert _loaded_width(browser, img) > 100
    browser.get(server + "/p/uitest/runs")
    for box in browser.find_elements(By.CSS_SELECTOR, "input[name=run]"):
        box.click()
    browser.find_element(By.CSS_SELECTOR, "button[type=submit]").click()
    _wait_for_url(browser, "/p/uitest/compare?")
    assert browser.find_elements(By.CSS_SELECTOR, "svg.plot polyline")
    browser.get(server + "/p/uitest/report")
    assert browser.find_element(By.TAG_NAME, "h1").text == "UI test report"
    report_img = browser.find_element(By.CSS_SELECTOR, ".report img")
    assert _loaded_width(browser, report_img) > 100


def _loaded_width(browser, img) -> int:
    """The image's natural width once it has loaded (waits: a loaded machine serves slowly)."""
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(browser, 30).until(lambda b: b.execute_script("return arguments[0].complete", img))
    return browser.execute_script("return arguments[0].naturalWidth", img)


def _wait_for_url(browser, part: str) -> None:
    """Wait for a click's navigation (a click returns before the next page has loaded)."""
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(browser, 30).until(lambda b: part in b.current_url and b.execute_script(
        "return document.readyState") == "complete")
