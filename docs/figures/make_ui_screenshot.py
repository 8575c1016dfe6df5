"""Regenerate docs/figures/ui.png: the web view of the main job, in headless chromium.

Run the main job first (``pipe run configs/door_simplified.yaml``), then
``python docs/figures/make_ui_screenshot.py``. Needs chromium and chromedriver
(``apt-get install chromium chromium-driver``) and selenium.
"""

from __future__ import annotations

import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import uvicorn
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

from pipeline.ui.app import create_app

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app([ROOT / "configs" / "door_simplified.yaml"]),
                                           host="127.0.0.1", port=port, log_level="warning"))
    threading.Thread(target=server.run, daemon=True).start()
    while not server.started:
        time.sleep(0.05)
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--window-size=1500,900", f"--user-data-dir={tempfile.mkdtemp()}"):
        opts.add_argument(flag)
    driver = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        driver.get(f"http://127.0.0.1:{port}/p/door_simplified")
        driver.save_screenshot(str(ROOT / "docs" / "figures" / "ui.png"))
    finally:
        driver.quit()
        server.should_exit = True


if __name__ == "__main__":
    main()
