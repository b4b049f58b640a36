"""The studio in a real browser (Playwright driving chromium, WebGL on SwiftShader).

The line is spoken once for the module; each test gets its own copy of that
shot, its own server and its own page in the module's one browser, so the
tests pass in any order: drag, delete and undo, a refused overlap, a CLI edit
underneath (409) and reloading, and the face's mouth moving between a closed
(MBP) and an open (AA) frame while the forehead stays put. Each action of the
page has a test that checks the files it changed (edits.usda and track.usda
bytes, ``usdface track``): retyping a word or its phonemes, dragging a word,
box and shift-click selection moved together, copy and paste, snapping to
frames, the options panel and its undo, the export menu, scrubbing with
sound, several voices as tracks, flagged markers and N, inserts that fit;
and the polish that can be measured (ellipses, dropped markers' text, the
ruler's end, a one-line header). The face test takes a screenshot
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
        tab = browser.new_page(viewport={"width": 1400, "height": 900})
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
    assert page.locator("#lane-0 .row.words .block").count() == len(shown["words"]) > 5
    assert page.locator(".marker.dropped").count() == sum(m["reduction"] == "dropped" for m in shown["markers"])
    assert page.locator("#lane-0 .row.expressions .block").count() == len(shown["expressions"])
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


def test_dragging_on_the_ruler_scrubs_the_face_with_the_sound_under_the_playhead(page):
    # the ruler canvas is moved to the visible part on the next scroll event, so x is taken from the
    # scroller, whose box does not move, and y from the ruler
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = 0; }")
    ruler = {"x": page.locator("#scroller").bounding_box()["x"], "y": page.locator("#ruler").bounding_box()["y"]}
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    y = ruler["y"] + 10
    assert page.evaluate("window.usdfaceStudio.scrubbable") == [True]
    grains = page.evaluate("window.usdfaceStudio.grains")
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
    # and a grain (60-80 ms) of the dialogue under the playhead sounded (Web Audio), at most one per grain's length
    assert page.evaluate("window.usdfaceStudio.grains") > grains
    grain = page.evaluate("window.usdfaceStudio.lastGrain")
    assert 0.06 <= grain["duration"] <= 0.08 and 0.4 - 2 / pps <= grain["offset"] <= seen[-1] + 1e-6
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


def test_an_edit_from_the_command_line_gives_the_page_a_409_and_reloading_drops_the_history(page, shot):
    marker = spoken(page, 2)
    block(page, spoken(page, 4)["name"]).click()
    before = edit_count(page)
    page.keyboard.press("Delete")
    assert wait_for_edit(page, before)["status"] == 200 and not page.is_disabled("#undo")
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
    assert page.is_disabled("#undo") and state(page)["history"] == {"undo": 0, "redo": 0}  # the page's and the server's history went
    before = edit_count(page)
    page.keyboard.press("Control+z")
    assert wait_for_edit(page, before)["status"] == 400 and "nothing to undo" in page.inner_text("#message")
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


def test_edits_for_markers_the_track_no_longer_has_are_reported(browser, shot):
    edits = shot / "edits.usda"
    edits.write_text(edits.read_text() + '\nover "Shot"\n{\n    over "VisemeTrack"\n    {\n        over "w099_p00"\n        {\n            double intensity = 0.5\n        }\n    }\n}\n')
    with studio_page(browser, shot) as tab:
        assert "w099_p00" in tab.inner_text("#message") and "no longer has" in tab.inner_text("#message")
        assert tab.get_attribute("#message", "title") == tab.inner_text("#message")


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
        row = tab.locator("#lane-0 .row.words")
        assert row.get_attribute("lang") == "ar" and row.get_attribute("dir") == "rtl"
        words = tab.locator("#lane-0 .row.words .block")
        assert sorted(words.all_inner_texts()) == sorted(w for w, _ in LINES["ar"][1])
        assert words.first.evaluate("e => getComputedStyle(e).direction") == "rtl"
        assert tab.locator("#lane-0 .row.phonemes").get_attribute("lang") == "ar-fonipa"
        assert "ħ" in tab.locator("#lane-0 .row.phonemes").inner_text()
        assert "ar" in tab.inner_text(".label.words")


# -- the page's word, selection, options, export, scrubbing, voices and review actions -------------------------------


def lane(page, track: int = 0):
    return page.locator(f"#lane-{track}")


def word_block(page, index: int, track: int = 0):
    return lane(page, track).locator(f'.row.words .block[data-index="{index}"]')


def files_of(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in ("edits.usda", "track.usda")}


def scroll_to(page, seconds: float) -> None:
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    page.locator("#scroller").evaluate(f"(el) => {{ el.scrollLeft = {max(0.0, seconds * pps - 300)}; }}")


def test_double_clicking_a_word_retypes_its_text_or_its_phonemes(page, shot):
    words = state(page)["words"]
    palm = next(w for w in words if w["word"].lower() == "palm")
    before = (shot / "edits.usda").read_bytes()
    word_block(page, palm["index"]).dblclick()
    assert page.input_value("#word-text") == palm["word"] and page.input_value("#word-phonemes") == " ".join(palm["phonemes"])
    page.fill("#word-text", "calm")
    page.keyboard.press("Escape")  # cancels: nothing is sent
    assert not page.locator("#word-editor").count() and (shot / "edits.usda").read_bytes() == before
    word_block(page, palm["index"]).dblclick()
    page.fill("#word-text", "calm")
    heard = state(page)["audio"]
    peaks = "window.usdfaceStudio.state.waveform.peaks.reduce((a, b) => a + b, 0)"
    level = page.evaluate(peaks)
    count = edit_count(page)
    page.keyboard.press("Enter")
    assert wait_for_edit(page, count)["status"] == 200
    assert not page.locator("#word-editor").count()
    # the word was spoken again into another dialogue file: the page shows and plays that one
    assert state(page)["audio"] != heard
    page.wait_for_function(f"{peaks} !== {level}", timeout=10_000)
    bay = next(w for w in state(page)["words"] if w["word"].lower() == "bay")
    word_block(page, bay["index"]).dblclick()
    page.fill("#word-phonemes", "B AY")
    count = edit_count(page)
    page.keyboard.press("Enter")
    assert wait_for_edit(page, count)["status"] == 200
    listed = [m for m in track_json(shot).values() if m["active"]]
    assert any(m["word"].lower() == "calm" for m in listed) and not any(m["word"].lower() == "palm" for m in listed)
    said = [p for m in listed if m["word"].lower() == "bay" for p in m["phoneme"].split()]
    assert "AY" in said and "EY" not in said


def test_dragging_a_word_moves_it_with_its_markers(page, shot):
    word = state(page)["words"][4]
    own = [m for m in state(page)["markers"] if m["wordIndex"] == word["index"] and m["active"] and m["reduction"] != "dropped"]
    pps = page.evaluate("window.usdfaceStudio.pixelsPerSecond")
    count = edit_count(page)
    drag(page, word_block(page, word["index"]), 10)
    assert wait_for_edit(page, count)["status"] == 200
    listed = track_json(shot)
    shifts = [listed[m["name"]]["start"] - m["start"] for m in own]
    assert shifts == pytest.approx([shifts[0]] * len(own), abs=1e-6) and shifts[0] == pytest.approx(10 / pps, abs=1.5 / pps)


def select_by_band(page, first: dict, last: dict) -> None:
    """Drag a box over the viseme row's empty strip from the middle of ``first`` to the middle of ``last``."""
    a, b = block(page, first["name"]).bounding_box(), block(page, last["name"]).bounding_box()
    row = lane(page).locator(".row.visemes").bounding_box()
    y = row["y"] + row["height"] - 6  # under the blocks, where deleted markers' strips sit
    page.mouse.move(a["x"] + a["width"] / 2, y)
    page.mouse.down()
    page.mouse.move(b["x"] + b["width"] / 2, y, steps=4)
    page.mouse.up()


def test_a_box_and_shift_clicks_select_markers_that_move_together(page, shot):
    markers = [m for m in state(page)["markers"] if m["active"]]
    first, last = spoken(page, 1), spoken(page, 3)
    select_by_band(page, first, last)
    inside = [m["name"] for m in markers if m["start"] < last["start"] + last["duration"] / 2 and m["start"] + m["duration"] > first["start"] + first["duration"] / 2]
    assert sorted(page.evaluate("window.usdfaceStudio.selection")) == sorted(inside)
    extra = spoken(page, 5)
    block(page, extra["name"]).click(modifiers=["Shift"])
    block(page, first["name"]).click(modifiers=["Shift"])  # shift-click again takes it out
    chosen = sorted((set(inside) | {extra["name"]}) - {first["name"]})
    assert sorted(page.evaluate("window.usdfaceStudio.selection")) == chosen
    assert lane(page).locator(".marker.selected").count() == len(chosen)
    assert "markers selected" in page.inner_text("#marker-info")
    before = {m["name"]: m["start"] for m in markers}
    count = edit_count(page)
    drag(page, block(page, extra["name"]), 8)
    assert wait_for_edit(page, count)["status"] == 200
    listed = track_json(shot)
    shifts = {name: listed[name]["start"] - before[name] for name in chosen}
    assert max(shifts.values()) - min(shifts.values()) < 1e-6 and shifts[extra["name"]] > 0
    assert listed[first["name"]]["start"] == pytest.approx(before[first["name"]])


def test_copied_markers_paste_at_the_playhead(page, shot):
    a, b = spoken(page, 2), spoken(page, 3)
    block(page, a["name"]).click()
    block(page, b["name"]).click(modifiers=["Shift"])
    page.keyboard.press("Control+c")
    assert len(page.evaluate("window.usdfaceStudio.clipboard")) == 2
    at = round(state(page)["duration"] * 0.7, 3)
    page.evaluate(f"window.usdfaceStudio.seek({at})")
    names = {m["name"] for m in state(page)["markers"]}
    count = edit_count(page)
    page.keyboard.press("Control+v")
    assert wait_for_edit(page, count)["status"] == 200
    pasted = sorted((m for n, m in track_json(shot).items() if n not in names), key=lambda m: m["start"])
    assert [m["viseme"] for m in pasted] == [a["viseme"], b["viseme"]]
    assert pasted[0]["start"] == pytest.approx(at, abs=1e-3)
    assert pasted[1]["start"] - pasted[0]["start"] == pytest.approx(b["start"] - a["start"], abs=1e-5)
    assert [m["duration"] for m in pasted] == pytest.approx([a["duration"], b["duration"]], abs=1e-5)
    assert [m["intensity"] for m in pasted] == pytest.approx([a["intensity"], b["intensity"]])


def test_with_snapping_drags_and_edge_drags_land_on_frames(page, shot):
    fps = state(page)["fps"]
    page.check("#snap")
    marker, other = spoken(page, 0), spoken(page, 4)
    count = edit_count(page)
    drag(page, block(page, marker["name"]), 13)
    assert wait_for_edit(page, count)["status"] == 200
    count = edit_count(page)
    drag(page, block(page, other["name"]), 9, grip="end")
    assert wait_for_edit(page, count)["status"] == 200
    listed = track_json(shot)
    start = listed[marker["name"]]["start"]
    assert start * fps == pytest.approx(round(start * fps), abs=1e-6) and start != pytest.approx(marker["start"])
    moved = listed[other["name"]]
    end = moved["start"] + moved["duration"]
    assert moved["start"] == pytest.approx(other["start"]) and end * fps == pytest.approx(round(end * fps), abs=1e-6)


def test_the_options_panel_derives_the_track_again_and_undo_puts_back_both_files(page, shot):
    before = files_of(shot)
    page.select_option("#opt-reduction", "1")
    count = edit_count(page)
    page.click("#apply-options")
    assert wait_for_edit(page, count)["status"] == 200
    after = files_of(shot)
    assert after["track.usda"] != before["track.usda"]
    assert state(page)["visemeSet"] == "fd16" and page.input_value("#opt-visemes") == "fd16"
    assert {m["viseme"] for m in track_json(shot).values()} <= set(__import__("usdface.visemes", fromlist=["viseme_set"]).viseme_set("fd16").visemes)
    count = edit_count(page)
    page.keyboard.press("Control+z")
    assert wait_for_edit(page, count)["status"] == 200
    assert files_of(shot) == before
    assert page.input_value("#opt-reduction") == "3"
    count = edit_count(page)
    page.keyboard.press("Control+Shift+z")
    assert wait_for_edit(page, count)["status"] == 200
    assert files_of(shot) == after


def test_the_export_menu_downloads_each_format_and_writes_nothing(page, shot, tmp_path):
    from usdface.interchange import adapter

    listing = {p.name: p.stat().st_mtime_ns for p in shot.iterdir()}
    offered = page.locator("#export option").evaluate_all("(options) => options.map((o) => o.value).filter(Boolean)")
    assert {"rhubarb-tsv", "papagayo", "moho", "textgrid", "srt", "webvtt"} <= set(offered)
    for name in ("papagayo", "textgrid", "moho"):
        with page.expect_download() as info:
            page.select_option("#export", name)
        download = info.value
        assert download.suggested_filename == f"{shot.name}{adapter(name).suffixes[0]}"
        saved = tmp_path / download.suggested_filename
        download.save_as(saved)
        assert saved.read_bytes() == adapter(name).export_bytes(shot)
    assert {p.name: p.stat().st_mtime_ns for p in shot.iterdir()} == listing


def test_several_voices_are_lane_groups_each_saved_to_its_own_shot(browser, spoken_shot, tmp_path):
    voices = [tmp_path / "alice", tmp_path / "bob"]
    for folder in voices:
        shutil.copytree(spoken_shot, folder)
    untouched = (voices[0] / "edits.usda").read_bytes()
    with studio_page(browser, voices) as tab:
        assert tab.locator(".lane").count() == 2 and tab.locator(".label.title").all_inner_texts() == ["1 \u00b7 alice", "2 \u00b7 bob"]
        marker = spoken(tab, 3)
        target = lane(tab, 1).locator(f'.marker[data-name="{marker["name"]}"]')
        target.click()
        assert tab.evaluate("window.usdfaceStudio.track") == 1 and "current" in lane(tab, 1).get_attribute("class")
        count = edit_count(tab)
        tab.keyboard.press("Delete")
        result = wait_for_edit(tab, count)
        assert result["status"] == 200 and result["track"] == 1
        assert f'over "{marker["name"]}"' in (voices[1] / "edits.usda").read_text()
        assert (voices[0] / "edits.usda").read_bytes() == untouched
        assert not tab.is_disabled("#undo")
        lane(tab, 0).locator(f'.marker[data-name="{marker["name"]}"]').click()
        assert tab.evaluate("window.usdfaceStudio.track") == 0 and tab.is_disabled("#undo")  # each track has its own history
        tab.click(".label.title[data-track='1']")
        count = edit_count(tab)
        tab.keyboard.press("Control+z")
        assert wait_for_edit(tab, count)["status"] == 200
        assert track_json(voices[1])[marker["name"]]["active"]
        assert (voices[0] / "edits.usda").read_bytes() == untouched


def flag(folder: Path, names: list[str]) -> None:
    """Mark the starts of ``names`` as unsure (confidence 0.05) in the shot's edits.usda, as an aligner would have."""
    from pxr import Sdf

    layer = Sdf.Layer.FindOrOpen(str(folder / "edits.usda"))
    for name in names:
        spec = Sdf.CreatePrimInLayer(layer, f"/Shot/VisemeTrack/{name}")
        Sdf.AttributeSpec(spec, "confidence", Sdf.ValueTypeNames.Float).default = 0.05
    layer.Save()


def test_flagged_markers_are_highlighted_and_n_jumps_between_them(browser, shot):
    from usdface.studio import ShotSession

    markers = [m for m in ShotSession(shot).state()["markers"] if m["active"] and m["wordIndex"] >= 0 and m["reduction"] != "dropped"]
    chosen = [markers[2], markers[6]]
    flag(shot, [m["name"] for m in chosen])
    with studio_page(browser, shot) as tab:
        assert sorted(tab.locator(".marker.flagged").evaluate_all("(els) => els.map((e) => e.dataset.name)")) == sorted(m["name"] for m in chosen)
        assert "2" in tab.inner_text("#review-info")
        tab.keyboard.press("n")
        assert tab.evaluate("window.usdfaceStudio.selection") == [chosen[0]["name"]]
        assert tab.evaluate("window.usdfaceStudio.time") == pytest.approx(chosen[0]["start"])
        tab.keyboard.press("n")
        assert tab.evaluate("window.usdfaceStudio.selection") == [chosen[1]["name"]]
        tab.keyboard.press("Shift+N")
        assert tab.evaluate("window.usdfaceStudio.selection") == [chosen[0]["name"]]
        assert "flagged" in tab.inner_text("#marker-info")


def test_an_insert_at_the_playhead_fits_the_room_there(page, shot):
    marker = spoken(page, 3)
    at = round(marker["start"] + marker["duration"] * 0.6, 3)
    page.evaluate(f"window.usdfaceStudio.seek({at})")
    assert page.input_value("#insert-duration") == "0.12"
    names = {m["name"] for m in state(page)["markers"]}
    count = edit_count(page)
    page.click("#insert")
    assert wait_for_edit(page, count)["status"] == 200
    inserted = [m for n, m in track_json(shot).items() if n not in names]
    assert len(inserted) == 1 and inserted[0]["start"] == pytest.approx(at) and 0.01 <= inserted[0]["duration"] <= 0.12


def test_the_polish_labels_dropped_markers_header_and_ruler(page):
    shown = state(page)
    # a label too long for its block ends in an ellipsis and the block's tooltip says it all
    cut = page.locator(".marker .vis").evaluate_all(
        "(els) => els.filter((e) => e.scrollWidth > e.clientWidth).map((e) => [getComputedStyle(e).textOverflow, e.textContent, e.parentElement.title])")
    assert cut and all(overflow == "ellipsis" and text in title for overflow, text, title in cut)
    assert page.locator(".row.words .block").first.evaluate("(e) => getComputedStyle(e).textOverflow") == "ellipsis"
    # dropped markers: not faded as a whole, their text on a dark ground
    dropped = page.locator(".marker.dropped").first
    assert dropped.evaluate("(e) => getComputedStyle(e).opacity") == "1"
    assert dropped.locator(".vis").evaluate("(e) => getComputedStyle(e).backgroundColor") not in ("rgba(0, 0, 0, 0)", "transparent")
    # the ruler and the waveform stop at the end of the line
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = el.scrollWidth; }")
    page.evaluate("new Promise((resolve) => requestAnimationFrame(resolve))")
    scroller = page.locator("#scroller").bounding_box()
    left = page.locator("#scroller").evaluate("(el) => el.scrollLeft")
    end = scroller["x"] + shown["duration"] * page.evaluate("window.usdfaceStudio.pixelsPerSecond") - left
    for canvas in ("#ruler", "#lane-0 canvas.wave"):
        box = page.locator(canvas).bounding_box()
        assert box["x"] + box["width"] == pytest.approx(end, abs=1.5), canvas
    assert end < scroller["x"] + scroller["width"] - 20
    page.locator("#scroller").evaluate("(el) => { el.scrollLeft = 0; }")
    # a long message stays on one line, with an ellipsis and the whole text as its tooltip
    page.set_viewport_size({"width": 1000, "height": 900})
    one_line = page.locator("header").evaluate("(e) => e.getBoundingClientRect().height")
    marker = spoken(page, 1)
    page.uncheck("#trim")
    count = edit_count(page)
    drag(page, block(page, marker["name"]), (marker["duration"] + 0.03) * page.evaluate("window.usdfaceStudio.pixelsPerSecond"))
    result = wait_for_edit(page, count)
    page.check("#trim")
    assert result["status"] == 400
    message = page.locator("#message")
    assert message.evaluate("(e) => e.scrollWidth > e.clientWidth") and message.get_attribute("title") == result["error"]
    assert page.locator("header").evaluate("(e) => e.getBoundingClientRect().height") == pytest.approx(one_line)
    assert "--" not in result["error"]  # said for a person, not as command-line flags
    page.set_viewport_size({"width": 1400, "height": 900})
