"""The studio in a real browser (Playwright driving chromium, WebGL on SwiftShader).

The line is spoken once for the module; each test gets its own copy of that
shot, its own server and its own page in the module's one browser, so the
tests pass in any order: drag, delete and undo, a refused overlap, a CLI edit
underneath (409), and the face's mouth moving between a closed (MBP) and an
open (AA) frame while the forehead stays put. The face test takes a screenshot
of the studio; with ``USDFACE_DOCS_SCREENSHOT=1`` it replaces
``docs/images/studio.png`` (otherwise it stays in the test's folder).
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from usdface.studio import Studio

from .conftest import REPO, usdface_command

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--autoplay-policy=no-user-gesture-required",
]
LINE = "Bob and Pam met by the palm bay. Maybe papa is on the farm."
SCREENSHOT = REPO / "docs" / "images" / "studio.png"

pytestmark = pytest.mark.browser

sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed")
if not CHROMIUM.is_file() and shutil.which("chromium") is None:
    pytest.skip("no chromium browser installed (apt-get install chromium)", allow_module_level=True)


@pytest.fixture(scope="module")
def spoken_shot(tmp_path_factory) -> Path:
    """The line spoken once for the module; tests edit copies of it (``shot``)."""
    folder = tmp_path_factory.mktemp("studio_browser") / "shot"
    subprocess.run([*usdface_command(), "speak", LINE, "-o", str(folder)], check=True, capture_output=True, timeout=300)
    return folder


@pytest.fixture
def shot(spoken_shot, tmp_path) -> Path:
    """This test's own copy of the spoken shot, unedited."""
    folder = tmp_path / "studio-shot"
    shutil.copytree(spoken_shot, folder)
    return folder


@pytest.fixture(scope="module")
def browser():
    executable = str(CHROMIUM) if CHROMIUM.is_file() else shutil.which("chromium")
    with sync_api.sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield launched
        launched.close()


@contextlib.contextmanager
def studio_page(browser, folder: Path) -> Iterator:
    """A fresh page on a studio server of its own for the shot in ``folder``; no page error may happen on it."""
    with Studio(folder) as studio:
        tab = browser.new_page(viewport={"width": 1400, "height": 760})
        errors: list[str] = []
        tab.on("pageerror", lambda error: errors.append(str(error)))
        try:
            tab.goto(studio.url)
            tab.wait_for_function("window.usdfaceStudio && window.usdfaceStudio.ready", timeout=60_000)
            yield tab
        finally:
            tab.close()
    assert not errors, errors


@pytest.fixture
def page(browser, shot):
    """A fresh page on this test's own studio server for its own shot."""
    with studio_page(browser, shot) as tab:
        yield tab


def state(page) -> dict:
    return page.evaluate("window.usdfaceStudio.state")


def edit_count(page) -> int:
    return page.evaluate("(window.usdfaceStudio.lastEdit || {seq: 0}).seq")


def wait_for_edit(page, before: int) -> dict:
    try:
        page.wait_for_function(f"(window.usdfaceStudio.lastEdit || {{seq: 0}}).seq > {before}", timeout=30_000)
    except sync_api.TimeoutError:
        pytest.fail(f"the page sent no edit; it says: {page.evaluate('window.usdfaceStudio.message')!r}")
    return page.evaluate("window.usdfaceStudio.lastEdit")


def track_json(shot) -> dict[str, dict]:
    out = subprocess.run([*usdface_command(), "track", str(shot), "--format", "json", "--all"], check=True, capture_output=True, text=True, timeout=120)
    return {m["name"]: m for m in json.loads(out.stdout)}


def spoken(page, index: int = 0) -> dict:
    """The index-th spoken marker with spoken, kept neighbours on both sides."""
    active = [m for m in state(page)["markers"] if m["active"] and m["reduction"] != "dropped"]
    found = [m for a, m, b in zip(active, active[1:], active[2:]) if m["wordIndex"] >= 0 and min(a["duration"], m["duration"], b["duration"]) > 0.05]
    return found[index]


def block(page, name: str):
    return page.locator(f'.marker[data-name="{name}"]')


def drag(page, locator, dx: float, grip: str = "middle") -> None:
    box = locator.bounding_box()
    x = {"middle": box["x"] + box["width"] / 2, "end": box["x"] + box["width"] - 2}[grip]
    y = box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx / 2, y, steps=3)
    page.mouse.move(x + dx, y, steps=3)
    page.mouse.up()


def test_the_page_shows_the_timeline_and_the_face(page):
    shown = state(page)
    assert shown["expressions"], "the line is long enough for a generated blink"
    assert page.locator(".marker").count() == len(shown["markers"])
    assert page.locator("#row-words .block").count() == len(shown["words"]) > 5
    assert page.locator(".marker.dropped").count() == sum(m["reduction"] == "dropped" for m in shown["markers"])
    assert page.locator("#row-expressions .block").count() == len(shown["expressions"])
    assert "morph targets" in page.inner_text("#face-status")
    # click-to-seek on the ruler, arrows step one frame, space plays and pauses
    ruler = {"x": page.locator("#scroller").bounding_box()["x"], "y": page.locator("#ruler").bounding_box()["y"]}
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    page.mouse.click(ruler["x"] + pps * 1.0, ruler["y"] + 10)
    assert page.evaluate("window.usdfaceStudio.time") == pytest.approx(1.0, abs=2 / pps)
    frame = page.evaluate("window.usdfaceStudio.frame")
    page.keyboard.press("ArrowRight")
    assert page.evaluate("window.usdfaceStudio.frame") == frame + 1
    page.keyboard.press("Space")
    page.wait_for_function(f"window.usdfaceStudio.time > {(frame + 3) / shown['fps']}", timeout=10_000)
    page.keyboard.press("Space")
    assert not page.evaluate("window.usdfaceStudio.playing")
    for _ in range(3):
        page.click("#zoom-in")
    assert page.evaluate("window.usdfaceStudio.pixelsPerSecond") > 3 * pps
    last = shown["markers"][-1]
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = 0; }")
    zoomed = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    width = page.locator("#scroller").evaluate("(el) => el.clientWidth")
    assert last["start"] * zoomed > 2 * width  # the line is long enough at this zoom
    page.wait_for_function(f'!document.querySelector(\'.marker[data-name="{last["name"]}"]\')', timeout=5_000)
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = el.scrollWidth; }")
    page.wait_for_selector(f'.marker[data-name="{last["name"]}"]', timeout=5_000)
    for _ in range(3):
        page.click("#zoom-out")
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = 0; }")
    assert page.evaluate("window.usdfaceStudio.pixelsPerSecond") == pytest.approx(pps)


def test_dragging_on_the_ruler_scrubs_the_face(page):
    # the ruler canvas is moved to the visible part on the next scroll event, so x is taken from the
    # scroller, whose box does not move, and y from the ruler
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = 0; }")
    ruler = {"x": page.locator("#scroller").bounding_box()["x"], "y": page.locator("#ruler").bounding_box()["y"]}
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    y = ruler["y"] + 10
    page.mouse.move(ruler["x"] + pps * 0.4, y)
    page.mouse.down()
    drawn = page.evaluate("window.usdfaceStudio.preview.rendered")
    seen = []
    for step in range(1, 7):
        page.mouse.move(ruler["x"] + pps * (0.4 + 0.1 * step), y)
        page.evaluate("new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)))")
        seen.append(page.evaluate("window.usdfaceStudio.time"))
    page.mouse.up()
    assert seen == sorted(seen) and seen[-1] == pytest.approx(1.0, abs=2 / pps)
    assert page.evaluate("window.usdfaceStudio.preview.rendered") >= drawn + 5  # the face was drawn along the way
    page.mouse.move(ruler["x"] + pps * 0.2, y)  # the button is up: no more scrubbing
    assert page.evaluate("window.usdfaceStudio.time") == pytest.approx(1.0, abs=2 / pps)


def test_the_keyboard_steps_frames_after_the_menu_and_the_trim_box_are_used(page, shot):
    posted: list[str] = []
    page.on("request", lambda request: posted.append(request.url.rsplit("/", 1)[-1]) if request.method == "POST" else None)
    marker = spoken(page, 4)
    block(page, marker["name"]).click()
    before = edit_count(page)
    other = next(v["name"] for v in state(page)["visemes"] if v["name"] != marker["viseme"])
    page.select_option("#viseme-select", other)
    assert wait_for_edit(page, before)["status"] == 200
    frame = page.evaluate("window.usdfaceStudio.frame")
    page.keyboard.press("ArrowRight")  # steps a frame; does not pick the next viseme in the menu
    assert page.evaluate("window.usdfaceStudio.frame") == frame + 1
    assert page.input_value("#viseme-select") == other, "the arrow key picked another viseme in the menu"
    assert edit_count(page) == before + 1
    page.uncheck("#trim")
    page.keyboard.press("Space")  # plays; does not flip the box back
    assert not page.is_checked("#trim")
    assert page.evaluate("window.usdfaceStudio.playing")
    page.keyboard.press("Space")
    page.check("#trim")
    before = edit_count(page)
    page.keyboard.press("Control+z")
    assert wait_for_edit(page, before)["status"] == 200
    assert track_json(shot)[marker["name"]]["viseme"] == marker["viseme"]
    # the undo's reply came after every request sent before it: the page sent the replace and the undo, nothing else
    assert posted == ["edit", "undo"], posted


def test_dragging_a_marker_and_its_edge_retimes_it(page, shot):
    marker = spoken(page, 0)
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    before = edit_count(page)
    drag(page, block(page, marker["name"]), 12)
    result = wait_for_edit(page, before)
    assert result["status"] == 200, result
    moved = track_json(shot)[marker["name"]]
    assert moved["start"] == pytest.approx(marker["start"] + 12 / pps, abs=1.5 / pps)
    assert moved["edited"] and f'over "{marker["name"]}"' in (shot / "edits.usda").read_text()
    assert "edited" in block(page, marker["name"]).get_attribute("class")

    other = spoken(page, 3)
    before = edit_count(page)
    drag(page, block(page, other["name"]), 8, grip="end")
    assert wait_for_edit(page, before)["status"] == 200
    stretched = track_json(shot)[other["name"]]
    assert stretched["start"] == pytest.approx(other["start"])
    assert stretched["duration"] == pytest.approx(other["duration"] + 8 / pps, abs=2.5 / pps)


def test_dragging_an_expression_key_moves_it(page, shot):
    key = state(page)["expressions"][0]
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    page.locator("#scroller").evaluate(f"(el) => {{ el.scrollLeft = {max(0.0, key['start'] * pps - 200)}; }}")
    before = edit_count(page)
    drag(page, page.locator(f'.key[data-name="{key["name"]}"]'), -10)
    assert wait_for_edit(page, before)["status"] == 200
    assert f'over "{key["name"]}"' in (shot / "edits.usda").read_text()
    moved = next(k for k in state(page)["expressions"] if k["name"] == key["name"])
    assert moved["start"] == pytest.approx(key["start"] - 10 / pps, abs=1.5 / pps)
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = 0; }")


def test_delete_then_undo_restores_the_bytes(page, shot):
    marker = spoken(page, 5)
    before_bytes = (shot / "edits.usda").read_bytes()
    block(page, marker["name"]).click()
    before = edit_count(page)
    page.keyboard.press("Delete")
    assert wait_for_edit(page, before)["status"] == 200
    assert not track_json(shot)[marker["name"]]["active"]
    assert "deleted" in block(page, marker["name"]).get_attribute("class")
    before = edit_count(page)
    page.keyboard.press("Control+z")
    assert wait_for_edit(page, before)["status"] == 200
    assert (shot / "edits.usda").read_bytes() == before_bytes
    before = edit_count(page)
    page.keyboard.press("Control+Shift+z")
    assert wait_for_edit(page, before)["status"] == 200
    assert not track_json(shot)[marker["name"]]["active"]
    before = edit_count(page)
    page.keyboard.press("Control+z")
    assert wait_for_edit(page, before)["status"] == 200
    assert (shot / "edits.usda").read_bytes() == before_bytes


def test_an_overlap_is_refused_on_screen_and_nothing_is_written(page, shot):
    marker = spoken(page, 1)
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    before_bytes = (shot / "edits.usda").read_bytes()
    page.uncheck("#trim")
    try:
        before = edit_count(page)
        drag(page, block(page, marker["name"]), (marker["duration"] + 0.03) * pps)
        result = wait_for_edit(page, before)
    finally:
        page.check("#trim")
    assert result["status"] == 400
    assert "overlap" in page.inner_text("#message")
    assert "error" in page.get_attribute("#message", "class")
    assert (shot / "edits.usda").read_bytes() == before_bytes
    assert block(page, marker["name"]).bounding_box()["x"] == pytest.approx(block(page, marker["name"]).bounding_box()["x"])
    assert track_json(shot)[marker["name"]]["start"] == pytest.approx(marker["start"])


def test_an_edit_from_the_command_line_gives_the_page_a_409(page, shot):
    marker = spoken(page, 2)
    subprocess.run([*usdface_command(), "edit", "intensity", str(shot), marker["name"], "0.4"], check=True, capture_output=True, timeout=120)
    cli_bytes = (shot / "edits.usda").read_bytes()
    block(page, marker["name"]).click()
    before = edit_count(page)
    page.keyboard.press("Delete")
    result = wait_for_edit(page, before)
    assert result["status"] == 409
    assert page.is_visible("#conflict")
    assert (shot / "edits.usda").read_bytes() == cli_bytes
    page.click("#reload")
    page.wait_for_function("document.getElementById('conflict').hidden")
    assert next(m for m in state(page)["markers"] if m["name"] == marker["name"])["intensity"] == pytest.approx(0.4)
    block(page, marker["name"]).click()
    before = edit_count(page)
    page.keyboard.press("Delete")
    assert wait_for_edit(page, before)["status"] == 200
    assert track_json(shot)[marker["name"]]["intensity"] == pytest.approx(0.4)
    assert not track_json(shot)[marker["name"]]["active"]


def _frame_of(shown: dict, viseme: str, weights: np.ndarray) -> list[int]:
    fps, column = shown["fps"], shown["channels"].index(viseme)
    frames = []
    for m in shown["markers"]:
        if m["active"] and m["viseme"] == viseme and m["reduction"] != "dropped":
            frame = int(round((m["start"] + m["duration"] / 2) * fps))
            if weights[frame, column] > 0.5:
                frames.append(frame)
    return frames


def _canvas(page, frame: int, folder: Path) -> np.ndarray:
    import OpenImageIO as oiio

    page.evaluate(f"window.usdfaceStudio.seekFrame({frame})")
    page.evaluate("new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)))")
    path = folder / f"face_{frame}.png"
    page.locator("#face").screenshot(path=str(path))
    return oiio.ImageBuf(str(path)).get_pixels(oiio.UINT8)[:, :, :3].astype(np.int16)


def test_the_face_shows_the_baked_weights_of_the_frame(page, tmp_path):
    shown = state(page)
    weights = np.frombuffer(base64.b64decode(shown["weights"]), dtype="<f4").reshape(shown["frames"], -1)
    calm = [shown["channels"].index(c) for c in ("blink", "browRaise") if c in shown["channels"]]
    pairs = [(a, b) for a in _frame_of(shown, "MBP", weights) for b in _frame_of(shown, "AA", weights)
             if np.allclose(weights[a, calm], weights[b, calm], atol=1e-3)]
    assert pairs, "the line has no MBP and AA frames with the same blink and brow"
    closed, open_ = (_canvas(page, frame, tmp_path) for frame in pairs[0])
    background = closed[2, 2]
    rows = np.flatnonzero((np.abs(closed - background).sum(axis=2) > 30).any(axis=1))
    top, height = rows[0], rows[-1] - rows[0]
    changed = (np.abs(closed - open_).max(axis=2) > 24)
    forehead = changed[top + int(0.03 * height): top + int(0.15 * height)]
    mouth = changed[top + int(0.45 * height): top + int(0.72 * height)]
    assert forehead.sum() == 0
    assert mouth.sum() > 200

    page.evaluate(f"window.usdfaceStudio.seekFrame({pairs[0][1]})")
    block(page, spoken(page, 0)["name"]).click()
    target = SCREENSHOT if os.environ.get("USDFACE_DOCS_SCREENSHOT") == "1" else tmp_path / "studio.png"
    target.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(target))
    assert target.stat().st_size > 10_000


def test_edits_for_markers_the_track_no_longer_has_are_reported(browser, tmp_path):
    folder = tmp_path / "shot"
    subprocess.run([*usdface_command(), "speak", "Map it.", "-o", str(folder)], check=True, capture_output=True, timeout=300)
    edits = folder / "edits.usda"
    edits.write_text(edits.read_text() + '\nover "Shot"\n{\n    over "VisemeTrack"\n    {\n        over "w099_p00"\n        {\n            double intensity = 0.5\n        }\n    }\n}\n')
    with Studio(folder) as studio:
        tab = browser.new_page()
        try:
            tab.goto(studio.url)
            tab.wait_for_function("window.usdfaceStudio && window.usdfaceStudio.ready", timeout=60_000)
            assert "w099_p00" in tab.inner_text("#message") and "no longer has" in tab.inner_text("#message")
        finally:
            tab.close()


def test_an_arabic_shot_reads_right_to_left_in_its_own_script(browser, tmp_path):
    """The words row of an Arabic shot: lang and dir set, each word's text right to left, the IPA phones labelled as IPA."""
    import soundfile

    from usdface.pipeline import ShotOptions, build_shot
    from usdface.usd.shot import prepare_folder

    from .test_track_language import LINES, ipa_track

    track = ipa_track("ar")
    paths = prepare_folder(tmp_path / "arabic")
    soundfile.write(paths.dialogue, np.zeros(int(track.duration * 16000) + 1, dtype=np.int16), 16000)
    build_shot(track, paths, ShotOptions(language="ar", level_articulation=False), paths.dialogue)
    with studio_page(browser, paths.folder) as tab:
        row = tab.locator("#row-words")
        assert row.get_attribute("lang") == "ar" and row.get_attribute("dir") == "rtl"
        words = tab.locator("#row-words .block")
        assert sorted(words.all_inner_texts()) == sorted(w for w, _ in LINES["ar"][1])
        assert words.first.evaluate("e => getComputedStyle(e).direction") == "rtl"
        assert tab.locator("#row-phonemes").get_attribute("lang") == "ar-fonipa"
        assert "ħ" in tab.locator("#row-phonemes").inner_text()
        assert "ar" in tab.inner_text(".label.words")
