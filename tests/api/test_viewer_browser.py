"""``/viewer`` in a real headless Chromium (Debian's, driven by Playwright), on the mini table.

WebGL there is software rendering (``--enable-unsafe-swiftshader``). One browser page for the
module, used in order: it loads with no request outside the server and no console error, the
hand is drawn, changing the width changes the drawing, a click on the map picks that size, a
box shows its ranked grasps, a late answer for an earlier choice of hand is dropped, and an
ungraspable size shows the API's reason. Skips without Chromium or Playwright.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import numpy as np
import pytest

from service.api.app import create_app
from tests.api.browser import chromium, live_server
from tests.api.conftest import KERNEL_TIMEOUT, copy_store, make_settings

__all__ = ["chromium"]  # a fixture: pytest finds it by name in this module

sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is a dev dependency")
Image = pytest.importorskip("PIL.Image", reason="Pillow decodes the screenshots")

LAUNCH_ARGS = [
    "--no-sandbox",
    "--enable-unsafe-swiftshader",  # WebGL without a GPU
    "--use-angle=swiftshader",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",  # as offline
]
SETTLE_MS = 30_000
BACKGROUND = np.array([0xF4, 0xF5, 0xF7])


@pytest.fixture(scope="module")
def server(seeded_template: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    url = copy_store(seeded_template, tmp_path_factory.mktemp("viewer") / "grasp.db")
    app = create_app(make_settings(url))
    with live_server(app) as base:
        assert app.state.grasp.kernels_ready.wait(KERNEL_TIMEOUT), "kernels not ready"
        yield base


class Page:
    """The viewer in one browser page, with everything it requested and logged."""

    def __init__(self, page: Any, base: str) -> None:
        self.page = page
        self.base = base
        self.requests: list[str] = []
        self.problems: list[str] = []
        page.on("request", lambda r: self.requests.append(r.url))
        page.on("pageerror", lambda e: self.problems.append(f"page error: {e}"))
        page.on(
            "console",
            lambda m: (
                self.problems.append(f"console {m.type}: {m.text}")
                if m.type in ("error", "warning")
                else None
            ),
        )

    def drawn(self, count_before: int) -> str:
        """Wait for the next drawing after ``count_before``; its state (drawn or refused)."""
        # a selector, not a JS predicate: the page's CSP forbids eval, which predicates use
        self.page.wait_for_selector(
            f'#scene[data-drawn]:not([data-drawn="{count_before}"])', timeout=SETTLE_MS
        )
        return str(self.page.locator("#scene").get_attribute("data-state"))

    def count(self) -> int:
        return int(self.page.locator("#scene").get_attribute("data-drawn") or 0)

    def set_input(self, selector: str, value: str) -> str:
        before = self.count()
        self.page.fill(selector, value)
        return self.drawn(before)

    def scene_pixels(self) -> np.ndarray:
        png = self.page.locator("#scene canvas").screenshot()
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)

    def hand_mask(self) -> np.ndarray:
        """The pixels the hand covers: what changes when "show the hand" is unticked."""
        shown = self.scene_pixels()
        self.page.uncheck("#show-hand")
        hidden = self.scene_pixels()
        self.page.check("#show-hand")
        return np.asarray(np.abs(shown - hidden).sum(axis=-1) > 30)

    def fact(self, name: str) -> str:
        return str(self.page.locator(f'#facts dd[data-fact="{name}"]').inner_text())


@pytest.fixture(scope="module")
def viewer(chromium: str, server: str) -> Iterator[Page]:
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=LAUNCH_ARGS)
        try:
            page = Page(browser.new_page(viewport={"width": 1200, "height": 800}), server)
            page.page.goto(f"{server}/viewer")
            assert page.drawn(0) == "drawn", page.page.locator("#message").inner_text()
            yield page
        finally:
            browser.close()


def _api(server: str, body: dict[str, Any]) -> httpx.Response:
    return httpx.post(f"{server}/grasp", json={"hand": "allegro_right", **body}, timeout=30)


def test_the_page_loads_from_the_server_alone_without_errors(viewer: Page) -> None:
    outside = [u for u in viewer.requests if urlsplit(u).scheme not in ("data", "blob")]
    outside = [u for u in outside if not u.startswith(viewer.base + "/")]
    assert outside == [], "the viewer requested URLs outside the server"
    asked = {urlsplit(u).path for u in viewer.requests}
    assert {"/grasp", "/hands/allegro_right", "/hands/allegro_right/forward_kinematics"} <= asked
    assert "/tables/1/map" in asked
    assert viewer.problems == []


def test_the_hand_is_drawn_with_the_answers_figures(viewer: Page, server: str) -> None:
    pixels = viewer.scene_pixels()
    assert (np.abs(pixels - BACKGROUND).sum(axis=-1) > 30).mean() > 0.05, "a blank picture"
    assert viewer.hand_mask().mean() > 0.02, "no hand in the picture"
    answer = _api(server, {"height": 0.03, "width": 0.05}).json()
    assert viewer.fact("Q") == f"{answer['quality']['q']:.4f}"
    assert viewer.fact("region") == str(answer["region"])
    assert viewer.fact("table version") == "1"


def test_changing_the_width_changes_the_drawing(viewer: Page, server: str) -> None:
    before = viewer.hand_mask()
    assert viewer.set_input("#width", "60") == "drawn"
    after = viewer.hand_mask()
    changed = (before ^ after).mean()  # the hand itself moved, not just the object
    assert changed > 0.005, f"only {changed:.2%} of the picture changed"
    answer = _api(server, {"height": 0.03, "width": 0.06}).json()
    assert viewer.fact("Q") == f"{answer['quality']['q']:.4f}"


def test_a_click_on_the_map_shows_that_size(viewer: Page, server: str) -> None:
    grid = httpx.get(f"{server}/tables/1/map", timeout=30).json()
    i, j = 1, 2  # 20 mm high, 40 mm wide on the mini grid
    canvas = viewer.page.locator("#map")
    left, top, width, height = map(float, str(canvas.get_attribute("data-plot")).split(","))
    box = canvas.bounding_box()
    assert box is not None
    scale = box["width"] / float(str(canvas.get_attribute("width")))
    i0, rows, j0, cols = map(int, str(canvas.get_attribute("data-cells")).split(","))
    assert i0 <= i < i0 + rows and j0 <= j < j0 + cols
    x = (left + (j - j0 + 0.5) * width / cols) * scale
    y = (top + height - (i - i0 + 0.5) * height / rows) * scale
    before = viewer.count()
    canvas.click(position={"x": x, "y": y})
    assert viewer.drawn(before) == "drawn"
    assert float(viewer.page.input_value("#height")) == pytest.approx(grid["heights"][i] * 1000)
    assert float(viewer.page.input_value("#width")) == pytest.approx(grid["widths"][j] * 1000)
    answer = _api(server, {"height": grid["heights"][i], "width": grid["widths"][j]}).json()
    assert viewer.fact("Q") == f"{answer['quality']['q']:.4f}"


def test_a_box_shows_its_ranked_grasps(viewer: Page, server: str) -> None:
    viewer.set_input("#pz", "80")  # the box's centre, 80 mm above the support plane z = 0
    before = viewer.count()
    viewer.page.select_option("#mode", "box")
    assert viewer.drawn(before) == "drawn", viewer.page.locator("#message").inner_text()
    body = {
        "hand": "allegro_right",
        "box": {"size": [0.03, 0.1, 0.16], "pose": {"position": [0, 0, 0.08],
                                                    "orientation": [0, 0, 0, 1]}},
        "support": {"normal": [0, 0, 1], "offset": 0.0},
    }  # fmt: skip
    result = httpx.post(f"{server}/grasp/box", json=body, timeout=30).json()
    options = viewer.page.locator("#candidate option")
    assert options.count() == result["count"] >= 2
    for n in (0, 1):
        if n:
            before = viewer.count()
            viewer.page.select_option("#candidate", index=n)
            assert viewer.drawn(before) == "drawn"
        candidate = result["candidates"][n]
        assert viewer.fact("Q") == f"{candidate['q']:.4f}"
        assert viewer.fact("depth") == f"{1000 * candidate['depth']:.1f} mm"
    assert viewer.hand_mask().mean() > 0.01
    before = viewer.count()
    viewer.page.select_option("#mode", "size")
    assert viewer.drawn(before) == "drawn"


def test_the_last_hand_chosen_wins_whatever_answers_last(viewer: Page) -> None:
    held: list[Any] = []  # the request for leap_right's detail, answered only at the end
    viewer.page.route("**/hands/leap_right", held.append)
    try:
        viewer.page.select_option("#hand", "leap_right")
        viewer.page.wait_for_timeout(300)  # Playwright hands the route over meanwhile
        assert len(held) == 1
        before = viewer.count()
        viewer.page.select_option("#hand", "allegro_right")
        assert viewer.drawn(before) == "drawn"
        drawn = viewer.count()
        held[0].continue_()
        viewer.page.wait_for_timeout(500)
    finally:
        viewer.page.unroute("**/hands/leap_right")
    assert viewer.count() == drawn, "the late answer for the other hand was drawn"
    assert viewer.page.input_value("#hand") == "allegro_right"
    assert viewer.page.locator("#map-note").inner_text().startswith("Table set 1:")
    assert viewer.page.locator("#message").inner_text().startswith("Grasp for")
    assert viewer.problems == []


def test_an_ungraspable_size_shows_its_reason_and_no_hand(viewer: Page, server: str) -> None:
    viewer.set_input("#height", "70")
    assert viewer.set_input("#width", "80") == "refused"
    refusal = _api(server, {"height": 0.07, "width": 0.08})
    assert refusal.status_code == 422
    error = refusal.json()
    message = viewer.page.locator("#message")
    assert message.inner_text() == f"{error['error']}: {error['message']}"
    assert "error" in str(message.get_attribute("class"))
    assert viewer.hand_mask().mean() < 0.001  # the object alone
    # the console lines: Chromium's own note of each 422 answer, not a script error (one per
    # refused request: on an idle machine the height alone, 70 mm at the default width, is
    # asked and refused too, before the width changes)
    note = (
        "console error: Failed to load resource: the server responded with a status of 422 "
        "(Unprocessable Entity)"
    )
    assert viewer.problems and set(viewer.problems) == {note}, viewer.problems
    assert len(viewer.problems) <= 2, viewer.problems


def test_the_page_opens_on_the_services_default_hand(
    viewer: Page, seeded_template: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """A server whose default hand (GRASP_DEFAULT_HAND) is leap_right, neither the first hand
    of GET /hands nor the one with a table set: the page opens on leap_right; ``?hand=`` still
    wins. (The page above opens on allegro_right, this module's other server's default.)"""
    url = copy_store(seeded_template, tmp_path_factory.mktemp("viewer-default") / "grasp.db")
    app = create_app(make_settings(url, default_hand="leap_right"))
    with live_server(app) as base:
        assert app.state.grasp.kernels_ready.wait(KERNEL_TIMEOUT), "kernels not ready"
        hands = httpx.get(f"{base}/hands", timeout=30).json()
        assert [h["name"] for h in hands if h["default"]] == ["leap_right"]
        assert hands[0]["name"] != "leap_right"
        assert [h["name"] for h in hands if h["active_table_version"] is not None] == [
            "allegro_right"
        ]
        browser = viewer.page.context.browser
        assert browser is not None
        for query, hand in (("", "leap_right"), ("?hand=allegro_right", "allegro_right")):
            page = Page(browser.new_page(viewport={"width": 1200, "height": 800}), base)
            try:
                page.page.goto(f"{base}/viewer{query}")
                state = page.drawn(0)
                assert page.page.input_value("#hand") == hand, query
                asked = {urlsplit(u).path for u in page.requests}
                others = {f"/hands/{h['name']}" for h in hands} - {f"/hands/{hand}"}
                assert f"/hands/{hand}" in asked and not asked & others, (query, asked)
                message = page.page.locator("#message").inner_text()
                if hand == "leap_right":  # no table set: POST /grasp's 503 names the hand
                    assert state == "refused" and message.startswith("no_table: "), message
                    assert "leap_right" in message, message
                else:
                    assert state == "drawn", message
                    assert page.fact("table version") == "1"
            finally:
                page.page.close()


def test_a_grasp_type_is_chosen_and_the_map_follows_it(viewer: Page, server: str) -> None:
    """The mini store serves planar only: choosing tripod asks for it and shows the API's
    reason, with no map; the default order answers planar again, its map back."""
    viewer.problems.clear()
    viewer.set_input("#height", "30")
    assert viewer.set_input("#width", "50") == "drawn"
    assert viewer.fact("grasp type") == "planar (thumb, index, middle, ring)"
    before = viewer.count()
    viewer.page.select_option("#grasp-type", "tripod")
    assert viewer.drawn(before) == "refused"
    refusal = _api(server, {"height": 0.03, "width": 0.05, "grasp_type": "tripod"}).json()
    message = viewer.page.locator("#message").inner_text()
    assert message == f"{refusal['error']}: {refusal['message']}"
    assert refusal["error"] == "grasp_type_not_served"
    note = viewer.page.locator("#map-note").inner_text()
    assert note.startswith("No table set of this grasp type"), note
    before = viewer.count()
    viewer.page.select_option("#grasp-type", "")
    assert viewer.drawn(before) == "drawn"
    assert viewer.page.locator("#map-note").inner_text().startswith("Table set 1:")
    assert all("422" in p for p in viewer.problems), viewer.problems  # the refusal's note only
