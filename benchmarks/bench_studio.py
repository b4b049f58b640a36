"""Studio: an edit request to the new weights shown in the page (10 s and 65 s lines), a word aligned again within a 60 s line, and preview frame rate in headless chromium on the built-in and ICT-FaceKit heads."""

from __future__ import annotations

import shutil
import statistics
import tempfile
import time
from pathlib import Path

import httpx

import usdface
from usdface import ShotOptions
from usdface.studio import Studio

from .harness import Row

ICT_DIR = Path(__file__).resolve().parent.parent.parent / "shared" / "assets" / "ict-facekit" / "FaceXModel"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--autoplay-policy=no-user-gesture-required",
]
SENTENCE = "Bob and Pam met by the palm bay, and maybe papa will bring the map back before the boat leaves. "
# espeak-ng (en-us, its default rate) says the sentence in about 5.44 s: twelve of them last 65.3 s.
SENTENCE_S = 5.44
PLAY_S = 3.0
# Issue 25's goals: edit -> new weights in the page, per line length (s -> ms), and a word aligned again in a 60 s line.
EDIT_GOAL_MS = {10: 100.0, 65: 200.0}
RETYPE_LINE_S = 60
RETYPE_GOAL_S = 1.0
# The word the retype row corrects: the transcript has it wrong once, near the middle of the line.
SAID, MISHEARD = "bay", "day"


def _line(seconds: float) -> str:
    return SENTENCE * max(1, round(seconds / SENTENCE_S))


def _open(browser, url: str):
    page = browser.new_page(viewport={"width": 1400, "height": 760})
    page.goto(url)
    page.wait_for_function("window.usdfaceStudio && window.usdfaceStudio.ready", timeout=120_000)
    return page


def _page_latencies(page, repeat: int) -> list[dict]:
    """Edits made with the page's own intensity control; the page times request to rendered weights.

    Each is the page's ``lastEdit``: ``ms`` in all and its ``phases`` (the
    request and its JSON, taking the state in, the frame drawn).
    """
    shown = page.evaluate("window.usdfaceStudio.state")
    marker = next(m for m in shown["markers"] if m["active"] and m["wordIndex"] >= 0 and m["reduction"] != "dropped")
    page.locator(f'.marker[data-name="{marker["name"]}"]').click()
    times = []
    for number in range(repeat):
        before = page.evaluate("(window.usdfaceStudio.lastEdit || {seq: 0}).seq")
        page.evaluate(
            "(v) => { const el = document.getElementById('intensity'); el.value = v; el.dispatchEvent(new Event('change')); }",
            0.5 if number % 2 == 0 else 1.0,
        )
        page.wait_for_function(f"(window.usdfaceStudio.lastEdit || {{seq: 0}}).seq > {before}", timeout=60_000)
        result = page.evaluate("window.usdfaceStudio.lastEdit")
        if result["status"] != 200:
            raise RuntimeError(f"the studio refused a benchmark edit: {result}")
        times.append(result)
    return times


def _page_metrics(edits: list[dict]) -> dict[str, float]:
    """The median of the page's times, in all and per phase."""
    metrics = {"page_ms": statistics.median(e["ms"] for e in edits)}
    for phase in ("request", "adopt", "draw"):
        metrics[f"page_{phase}_ms"] = statistics.median(e["phases"][phase] for e in edits)
    return metrics


def _server_latencies(studio: Studio, repeat: int) -> list[float]:
    """The same edit over HTTP without the page: server work (edit, save, re-bake, state) plus transfer."""
    times = []
    with httpx.Client(base_url=studio.url, timeout=120) as client:
        state = client.get("api/state").json()
        marker = next(m for m in state["markers"] if m["active"] and m["wordIndex"] >= 0 and m["reduction"] != "dropped")
        version = state["version"]
        for number in range(repeat):
            started = time.perf_counter()
            reply = client.post("api/edit", json={"version": version, "action": {"type": "intensity", "marker": marker["name"], "value": 0.4 + 0.1 * (number % 2)}})
            times.append((time.perf_counter() - started) * 1000)
            version = reply.json()["version"]
    return times


def _session_latencies(studio: Studio, repeat: int) -> list[float]:
    """The same edit made on the studio's session in this process: the server's work alone, without HTTP or JSON."""
    session = studio.session
    state = session.state()
    marker = next(m for m in state["markers"] if m["active"] and m["wordIndex"] >= 0 and m["reduction"] != "dropped")
    version = state["version"]
    times = []
    for number in range(repeat):
        started = time.perf_counter()
        version = session.edit({"type": "intensity", "marker": marker["name"], "value": 0.6 + 0.1 * (number % 2)}, version)["version"]
        times.append((time.perf_counter() - started) * 1000)
    return times


def _fps(page) -> float:
    return page.evaluate(
        """(seconds) => new Promise((resolve) => {
            const studio = window.usdfaceStudio;
            studio.seekFrame(0);
            studio.play();
            const first = studio.preview.rendered, began = performance.now();
            setTimeout(() => {
                const frames = studio.preview.rendered - first, elapsed = (performance.now() - began) / 1000;
                if (studio.playing) studio.play();
                resolve(frames / elapsed);
            }, seconds * 1000);
        })""",
        PLAY_S,
    )


def _retype_seconds(folder: Path, repeat: int) -> tuple[list[float], float, int]:
    """Seconds to align one word again (open, ``retype_word``, save and re-bake) in a synced 60 s line.

    The line is espeak-ng speech synced as recorded dialogue against a
    transcript with one word wrong near its middle; each repeat corrects
    that word on a fresh copy of the shot. Also returns the line's length
    and the number of words.
    """
    from usdface.rework import retype_word
    from usdface.usd.edits import ShotEditor
    from usdface.usd.shot import open_shot

    sentences = max(1, round(RETYPE_LINE_S / SENTENCE_S))
    spoken = usdface.speak(SENTENCE * sentences, folder / "spoken")
    wrong = [SENTENCE] * sentences
    wrong[sentences // 2] = SENTENCE.replace(f" {SAID},", f" {MISHEARD},")
    synced = usdface.sync(spoken.parent / "dialogue.wav", folder / "synced", transcript="".join(wrong))
    track = ShotEditor(synced).track()
    misheard = sorted({c.marker.word_index for c in track.markers if c.marker.word.lower() == MISHEARD})
    if len(misheard) != 1:
        raise RuntimeError(f"the synced line should hold {MISHEARD!r} once; it holds word indices {misheard}")
    times = []
    for number in range(repeat):
        copy = folder / f"retype{number}"
        shutil.copytree(synced.parent, copy)
        held = open_shot(copy / synced.name)  # the face asset in USD's layer cache, as the studio holds it
        started = time.perf_counter()
        editor = ShotEditor(copy / synced.name)
        retype_word(editor, misheard[0], text=SAID)
        editor.save()
        times.append(time.perf_counter() - started)
        del held
        shutil.rmtree(copy)
    words = len({c.marker.word_index for c in track.markers if c.marker.word_index >= 0})
    return times, track.info.duration, words


def run(quick: bool) -> list[Row]:
    from playwright.sync_api import sync_playwright

    repeat = 3 if quick else 7
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
        try:
            for seconds, goal in EDIT_GOAL_MS.items():
                shot = usdface.speak(_line(seconds), Path(tmp) / f"shot{seconds}")
                with Studio(shot) as studio:
                    page = _open(browser, studio.url)
                    shown = _page_metrics(_page_latencies(page, repeat))
                    fps = _fps(page) if seconds == 10 else None
                    page.close()
                    server_ms = statistics.median(_server_latencies(studio, repeat))
                    session_ms = statistics.median(_session_latencies(studio, repeat))
                    frames, duration = studio.session.state()["frames"], studio.session.state()["duration"]
                metrics = {**shown, "http_ms": server_ms, "session_ms": session_ms, "frames": frames}
                if fps is not None:
                    metrics["preview_fps"] = fps
                rows.append(Row("studio", f"built-in head, {duration:.1f} s line at 24 fps: edit -> new weights in the page",
                                metrics=metrics, ratios={"page/goal": shown["page_ms"] / goal, "http/goal": server_ms / goal},
                                note=f"median of {repeat} intensity edits each way (the page; HTTP alone; ShotSession.edit in process); "
                                     f"goal <= {goal:.0f} ms; fps while playing, SwiftShader WebGL"))
            retype, duration, words = _retype_seconds(Path(tmp) / "retype", repeat)
            retype_s = statistics.median(retype)
            rows.append(Row("studio", f"a word aligned again within a {duration:.1f} s synced line ({words} words): open, retype_word, save",
                            metrics={"retype_s": retype_s, "fastest_s": min(retype)}, ratios={"retype/goal": retype_s / RETYPE_GOAL_S},
                            note=f"median of {repeat} corrections of a misheard word ({MISHEARD!r} -> {SAID!r}) on fresh copies of an "
                                 f"espeak-ng line synced as recorded dialogue; the re-bake included; goal <= {RETYPE_GOAL_S:g} s"))
            if (ICT_DIR / "generic_neutral_mesh.obj").is_file():
                from usdface.face import import_ict, write_face_asset

                face = write_face_asset(import_ict(ICT_DIR), Path(tmp) / "ict.usdc")
                shot = usdface.speak(_line(10), Path(tmp) / "shot_ict", options=ShotOptions(face=str(face)))
                with Studio(shot) as studio:
                    started = time.perf_counter()
                    page = _open(browser, studio.url)
                    load_s = time.perf_counter() - started
                    page_ms = _page_metrics(_page_latencies(page, repeat))["page_ms"]
                    fps = _fps(page)
                    page.close()
                rows.append(Row("studio", "ICT-FaceKit head (26,877 points, 53 shapes), 10 s line: preview",
                                metrics={"preview_fps": fps, "page_ms": page_ms, "page_load_s": load_s},
                                note="page load includes the glTF export of the head; SwiftShader WebGL on the CPU"))
        finally:
            browser.close()
    return rows
