"""Screenshot ``/viewer`` of a running service for the README (Debian's Chromium, Playwright).

    .venv/bin/python scripts/viewer_screenshot.py http://127.0.0.1:8000 docs/figures/viewer.png

Query parameters ``hand``, ``height`` and ``width`` (mm) choose what the page shows first.
"""

from __future__ import annotations

import argparse
import shutil

from playwright.sync_api import sync_playwright


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", help="the service's base URL")
    parser.add_argument("output", help="PNG file to write")
    parser.add_argument("--query", default="height=30&width=50", help="the page's parameters")
    parser.add_argument("--map-mode", default="region", help="region, q_table, q or held")
    parser.add_argument("--posture", default="grasp", help="pregrasp, grasp or squeeze")
    parser.add_argument("--chromium", default=shutil.which("chromium") or "chromium")
    args = parser.parse_args()
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=args.chromium,
            args=["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"],
        )
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        page.goto(f"{args.base}/viewer?{args.query}")
        page.wait_for_selector("#scene[data-drawn]", timeout=60_000)
        page.select_option("#map-mode", args.map_mode)
        drawn = page.locator("#scene").get_attribute("data-drawn")
        page.select_option("#posture", args.posture)
        if args.posture != "grasp":  # a new drawing
            page.wait_for_selector(f'#scene:not([data-drawn="{drawn}"])', timeout=60_000)
        page.wait_for_timeout(500)
        page.screenshot(path=args.output)
        browser.close()


if __name__ == "__main__":
    main()
