"""The studio server on a real shot: token, Host and Origin checks, edits, conflicts, undo and redo.

Each test talks HTTP to a real server on a free loopback port; the shot is
made by ``usdface speak`` and checked on disk and with ``usdface track``.
"""

from __future__ import annotations

import base64
import json
import socket
import subprocess

import httpx
import numpy as np
import pytest

from usdface.studio import Studio
from usdface.studio.server import is_loopback
from usdface.testing import assert_stage_valid

from .conftest import studio_url, usdface_command

LINE = "Bob and Pam met by the palm bay."


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    """The line as spoken, never edited: tests copy it."""
    folder = tmp_path_factory.mktemp("studio") / "spoken"
    subprocess.run([*usdface_command(), "speak", LINE, "-o", str(folder)], check=True, capture_output=True, timeout=300)
    return folder


@pytest.fixture(scope="module")
def shot(pristine):
    """The module's shot, edited by its tests in turn."""
    import shutil

    folder = pristine.parent / "shot"
    shutil.copytree(pristine, folder)
    return folder


@pytest.fixture(scope="module")
def studio(shot):
    with Studio(shot) as running:
        yield running


@pytest.fixture
def client(studio):
    with httpx.Client(base_url=studio.url, timeout=60) as http:
        yield http


def track_json(shot) -> dict[str, dict]:
    out = subprocess.run([*usdface_command(), "track", str(shot), "--format", "json", "--all"], check=True, capture_output=True, text=True, timeout=120)
    return {m["name"]: m for m in json.loads(out.stdout)}


def weights_of(state: dict) -> np.ndarray:
    return np.frombuffer(base64.b64decode(state["weights"]), dtype="<f4").reshape(state["frames"], len(state["channels"]))


def movable(state: dict) -> dict:
    """A spoken marker with a spoken neighbour on each side."""
    active = [m for m in state["markers"] if m["active"] and m["reduction"] != "dropped"]
    return next(m for a, m, b in zip(active, active[1:], active[2:]) if m["wordIndex"] >= 0 and a["duration"] > 0.04 and b["duration"] > 0.04)


def test_requests_without_the_token_or_from_elsewhere_are_refused(studio, client):
    root = f"http://localhost:{studio.port}"
    assert httpx.get(f"{root}/api/state").status_code == 403
    assert httpx.get(f"{root}/{'x' * len(studio.token)}/api/state").status_code == 403
    assert httpx.get(f"{root}/{studio.token}x/api/state").status_code == 403
    assert client.get("api/state").status_code == 200
    assert httpx.get(studio.url.rstrip("/"), follow_redirects=True).text == httpx.get(studio.url).text
    assert client.get("api/state", headers={"Host": f"attacker.example:{studio.port}"}).status_code == 403
    assert client.get("api/state", headers={"Host": "localhost:1"}).status_code == 403
    version = client.get("api/state").json()["version"]
    body = {"version": version, "action": {"type": "delete", "marker": "sil_start"}}
    refused = client.post("api/edit", json=body, headers={"Origin": "http://attacker.example"})
    assert refused.status_code == 403 and "origin" in refused.text
    form = client.post("api/edit", content=json.dumps(body), headers={"Content-Type": "text/plain"})
    assert form.status_code == 403
    assert client.get("api/edit").status_code == 405
    assert client.get("static/vendor/three-bundle.min.js").status_code == 200
    assert client.get("static/../session.py").status_code in (403, 404)


def test_a_retime_is_saved_as_an_override_and_rebaked(shot, client):
    state = client.get("api/state").json()
    before = weights_of(state)
    marker = movable(state)
    start = round(marker["start"] + 0.02, 3)
    reply = client.post("api/edit", json={"version": state["version"], "action": {"type": "retime", "marker": marker["name"], "start": start, "trim": True}})
    assert reply.status_code == 200, reply.text
    after = reply.json()
    assert after["version"] != state["version"]
    assert f'over "{marker["name"]}"' in (shot / "edits.usda").read_text()
    assert track_json(shot)[marker["name"]]["start"] == pytest.approx(start)
    assert not np.array_equal(before, weights_of(after))
    assert next(m for m in after["markers"] if m["name"] == marker["name"])["edited"]
    assert_stage_valid(shot / "shot.usda")


def test_refused_edits_leave_edits_usda_byte_identical(shot, client):
    state = client.get("api/state").json()
    marker = movable(state)
    # a marker that is baked (not dropped), so landing on its start is an overlap
    later = [m for m in state["markers"] if m["active"] and m["reduction"] != "dropped" and m["duration"] > 0
             and m["start"] > marker["start"] + 0.2][0]
    before = (shot / "edits.usda").read_bytes()
    cases = [
        ({"type": "retime", "marker": marker["name"], "start": later["start"]}, "overlap"),
        ({"type": "replace", "marker": marker["name"], "viseme": "NOPE"}, "NOPE"),
        ({"type": "retime", "marker": marker["name"], "start": state["duration"] + 5}, "within the line"),
        ({"type": "retime", "marker": "no_such_marker", "start": 0.1}, "no marker named"),
        ({"type": "explode"}, "unknown edit action"),
    ]
    for action, message in cases:
        reply = client.post("api/edit", json={"version": state["version"], "action": action})
        assert reply.status_code == 400, (action, reply.text)
        assert message in reply.json()["error"]
        assert (shot / "edits.usda").read_bytes() == before
    # A refused change does not linger in memory and ride along with the next edit.
    reply = client.post("api/edit", json={"version": state["version"], "action": {"type": "intensity", "marker": marker["name"], "value": 0.5}})
    assert reply.status_code == 200, reply.text
    text = (shot / "edits.usda").read_text()
    assert "NOPE" not in text
    assert track_json(shot)[marker["name"]]["start"] == pytest.approx(marker["start"])


def test_dragging_a_dropped_marker_with_trim_is_refused_not_an_internal_error(shot, client):
    state = client.get("api/state").json()
    dropped = next(m for m in state["markers"] if m["reduction"] == "dropped")
    before = (shot / "edits.usda").read_bytes()
    action = {"type": "retime", "marker": dropped["name"], "start": round(dropped["start"] + 0.01, 3), "trim": True}
    reply = client.post("api/edit", json={"version": state["version"], "action": action})
    assert reply.status_code == 400, reply.text
    assert "dropped by the reduction pass" in reply.json()["error"]
    assert (shot / "edits.usda").read_bytes() == before


def test_requests_of_the_wrong_type_or_size_are_refused_with_4xx(shot, client):
    state = client.get("api/state").json()
    marker = movable(state)
    before = (shot / "edits.usda").read_bytes()
    nested = f'{{"version": "{state["version"]}", "action": {"[" * 200_000 + "]" * 200_000}}}'
    cases = [
        (nested, 400, "JSON object"),
        (json.dumps({"version": state["version"], "action": {"type": "retime", "marker": marker["name"], "start": 10**400}}), 400, "finite number"),
        (json.dumps({"version": state["version"], "action": {"type": "retime", "marker": marker["name"], "start": marker["start"], "trim": "no"}}), 400, "true or false"),
        (json.dumps({"version": state["version"], "action": {"type": "insert", "viseme": "AA", "start": 0.1, "duration": 0.05, "trim": 1}}), 400, "true or false"),
        (json.dumps({"version": state["version"], "action": {"type": "retime", "marker": marker["name"], "duration": 1e-12}}), 400, "at least 0.01 s"),
        (json.dumps({"version": state["version"], "action": {"type": "expression", "expression": "smileClosed", "start": 0.1, "duration": 0.5, "ramp": 1e300}}), 400, "ramp"),
        (json.dumps({"version": state["version"], "action": {"type": "explode"}}) + " " * 1_000_000, 413, "at most 1,000,000"),
    ]
    for body, status, message in cases:
        reply = client.post("api/edit", content=body, headers={"Content-Type": "application/json"})
        assert reply.status_code == status, (body[:120], reply.text)
        assert message in reply.json()["error"]
        assert (shot / "edits.usda").read_bytes() == before


def test_a_body_declared_over_the_limit_is_refused_before_it_is_sent(studio):
    """The server answers 413 to the headers alone: it does not wait for 50 MB it will not read."""
    path = f"/{studio.token}/api/edit"
    head = (f"POST {path} HTTP/1.1\r\nHost: localhost:{studio.port}\r\nContent-Type: application/json\r\n"
            f"Content-Length: 50000000\r\n\r\n")
    with socket.create_connection(("127.0.0.1", studio.port), timeout=60) as sock:
        sock.sendall(head.encode() + b'{"version": "')
        answer = sock.recv(4096).decode("latin-1")
    assert answer.startswith("HTTP/1.1 413"), answer


def test_a_streamed_body_is_cut_off_past_the_limit(client):
    def chunks():
        for _ in range(40):
            yield b" " * 65_536

    try:
        reply = client.post("api/edit", content=chunks(), headers={"Content-Type": "application/json"})
    except httpx.TransportError:
        return  # the server stopped reading and closed the connection: refused all the same
    assert reply.status_code == 413, reply.text


def test_the_json_media_type_is_read_as_rfc_9110_says(shot, client):
    state = client.get("api/state").json()
    body = json.dumps({"version": state["version"], "action": {"type": "explode"}})
    for content_type in ("Application/JSON", "application/json; charset=utf-8", "application/json;charset=UTF-8", "APPLICATION/json ;q=1"):
        reply = client.post("api/edit", content=body, headers={"Content-Type": content_type})
        assert reply.status_code == 400 and "unknown edit action" in reply.json()["error"], (content_type, reply.text)
    for content_type in ("application/jsonp", "application/json-seq", "text/plain; x=application/json", "application/javascript"):
        reply = client.post("api/edit", content=body, headers={"Content-Type": content_type})
        assert reply.status_code == 403, (content_type, reply.text)


def test_undo_and_redo_restore_the_exact_bytes(shot, client):
    state = client.get("api/state").json()
    marker = movable(state)
    before = (shot / "edits.usda").read_bytes()
    deleted = client.post("api/edit", json={"version": state["version"], "action": {"type": "delete", "marker": marker["name"]}}).json()
    after = (shot / "edits.usda").read_bytes()
    assert after != before and not track_json(shot)[marker["name"]]["active"]
    undone = client.post("api/undo", json={"version": deleted["version"]})
    assert undone.status_code == 200, undone.text
    assert (shot / "edits.usda").read_bytes() == before
    assert track_json(shot)[marker["name"]]["active"]
    redone = client.post("api/redo", json={"version": undone.json()["version"]})
    assert redone.status_code == 200, redone.text
    assert (shot / "edits.usda").read_bytes() == after
    assert redone.json()["history"]["redo"] == 0
    restored = client.post("api/edit", json={"version": redone.json()["version"], "action": {"type": "restore", "marker": marker["name"]}})
    assert restored.status_code == 200 and track_json(shot)[marker["name"]]["active"]


def test_a_change_underneath_gives_409_and_loses_nothing(shot, client):
    state = client.get("api/state").json()
    marker = movable(state)
    subprocess.run([*usdface_command(), "edit", "intensity", str(shot), marker["name"], "0.3"], check=True, capture_output=True, timeout=120)
    cli_bytes = (shot / "edits.usda").read_bytes()
    reply = client.post("api/edit", json={"version": state["version"], "action": {"type": "delete", "marker": marker["name"]}})
    assert reply.status_code == 409 and reply.json()["conflict"]
    assert (shot / "edits.usda").read_bytes() == cli_bytes
    undo = client.post("api/undo", json={"version": state["version"]})
    assert undo.status_code == 409 and (shot / "edits.usda").read_bytes() == cli_bytes
    fresh = client.get("api/state").json()
    assert fresh["version"] == reply.json()["version"]
    assert next(m for m in fresh["markers"] if m["name"] == marker["name"])["intensity"] == pytest.approx(0.3)
    # The undo history before the outside change is gone: undoing cannot drop the CLI's edit.
    assert client.post("api/undo", json={"version": fresh["version"]}).status_code in (400, 409)
    assert (shot / "edits.usda").read_bytes() == cli_bytes


def test_expression_keys_are_added_moved_and_deleted(shot, client):
    state = client.get("api/state").json()
    added = client.post("api/edit", json={"version": state["version"], "action": {"type": "expression", "expression": "smileClosed", "start": 0.2, "duration": 0.8}})
    assert added.status_code == 200, added.text
    key = next(k for k in added.json()["expressions"] if k["expression"] == "smileClosed" and k["origin"] == "manual")
    moved = client.post("api/edit", json={"version": added.json()["version"], "action": {"type": "moveExpression", "key": key["name"], "start": 0.5}})
    assert moved.status_code == 200, moved.text
    assert next(k for k in moved.json()["expressions"] if k["name"] == key["name"])["start"] == pytest.approx(0.5)
    assert f'"{key["name"]}"' in (shot / "edits.usda").read_text()
    deleted = client.post("api/edit", json={"version": moved.json()["version"], "action": {"type": "deleteExpression", "key": key["name"]}})
    assert deleted.status_code == 200, deleted.text
    assert key["name"] not in {k["name"] for k in deleted.json()["expressions"]}
    assert f'"{key["name"]}"' not in (shot / "edits.usda").read_text()


def test_a_marker_is_inserted_with_room_made_for_it(shot, client):
    state = client.get("api/state").json()
    host = movable(state)
    at = round(host["start"] + host["duration"] / 3, 3)
    crowded = client.post("api/edit", json={"version": state["version"], "action": {"type": "insert", "viseme": "AA", "start": at, "duration": 0.05}})
    assert crowded.status_code == 400 and "overlap" in crowded.json()["error"]
    reply = client.post("api/edit", json={"version": state["version"], "action": {"type": "insert", "viseme": "AA", "start": at, "duration": 0.05, "trim": True}})
    assert reply.status_code == 200, reply.text
    inserted = next(m for m in reply.json()["markers"] if m["reduction"] == "inserted")
    assert inserted["start"] == pytest.approx(at) and inserted["viseme"] == "AA"
    listed = track_json(shot)
    assert listed[inserted["name"]]["reduction"] == "inserted"
    assert listed[host["name"]]["start"] + listed[host["name"]]["duration"] == pytest.approx(at)


def test_the_face_is_sent_as_glb_with_morph_targets(client):
    import pygltflib

    reply = client.get("api/face.glb")
    assert reply.status_code == 200 and reply.content[:4] == b"glTF"
    gltf = pygltflib.GLTF2.load_from_bytes(reply.content)
    names = {n for mesh in gltf.meshes for n in (mesh.extras or {}).get("targetNames", [])}
    assert set(client.get("api/state").json()["channels"]) <= names
    assert not gltf.animations


def test_the_command_prints_a_working_url(shot):
    with subprocess.Popen([*usdface_command(), "studio", str(shot), "--no-browser"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) as process:
        try:
            url = studio_url(process)
            assert "<canvas" in httpx.get(url).text
        finally:
            process.terminate()
            process.wait(timeout=30)


def test_another_host_than_loopback_is_warned_about_and_a_wildcard_prints_a_usable_url(shot, caplog):
    exposed = Studio(shot, host="0.0.0.0")  # not started: tests only listen on loopback
    assert "anyone who can reach this machine" in caplog.text
    assert exposed.url.startswith("http://127.0.0.1:")
    first, second = exposed.ready_lines()
    assert first == f"usdface studio: {exposed.url}"
    assert "listening on 0.0.0.0" in second and f"http://{socket.gethostname().lower()}:" in second
    assert Studio(shot, host="::").url.startswith("http://[::1]:")
    assert Studio(shot, host="192.168.1.5").url.startswith("http://192.168.1.5:")
    local = Studio(shot)
    assert local.ready_lines() == [f"usdface studio: {local.url}"] and local.url.startswith("http://localhost:")


def test_only_loopback_is_private():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")


def test_a_busy_port_is_a_clear_error(studio, shot):
    from usdface.errors import OutputError

    with pytest.raises(OutputError, match="cannot listen"):
        Studio(shot, port=studio.port).start()


def test_a_capture_layer_over_the_bake_is_what_the_page_shows_after_an_edit(tmp_path):
    from usdface.studio.session import ShotSession
    from usdface.usd.bake import write_anim_layer
    from usdface.usd.edits import ShotEditor

    folder = tmp_path / "shot"
    subprocess.run([*usdface_command(), "speak", "Map it.", "-o", str(folder)], check=True, capture_output=True, timeout=300)
    session = ShotSession(folder)
    before = session.state()
    captured = np.full((before["frames"], len(before["channels"])), 0.25, dtype=np.float32)
    write_anim_layer(folder / "capture.usdc", before["channels"], captured, before["fps"])
    editor = ShotEditor(folder / "shot.usda")
    editor.layer.subLayerPaths.insert(0, "./capture.usdc")
    editor.save()
    shown = session.state()
    assert shown["animationLayers"] == ["./capture.usdc"]
    assert np.allclose(weights_of(shown), 0.25)
    reply = session.edit({"type": "intensity", "marker": movable(shown)["name"], "value": 0.3}, shown["version"])
    assert np.allclose(weights_of(reply), 0.25)  # the capture still wins over the re-bake, as in usdview
    assert session.state()["animationLayers"] == ["./capture.usdc"]


def test_the_address_a_connection_came_in_on_is_an_allowed_host():
    from usdface.studio.guard import Guard

    guard = Guard(lambda scope, receive, send: None, "T" * 24, lambda: {"localhost:8800", "127.0.0.1:8800"})

    def scope(host: str, server: tuple[str, int], origin: str | None = None) -> dict:
        headers = [(b"host", host.encode())] + ([(b"origin", origin.encode())] if origin else [])
        return {"type": "http", "method": "GET", "path": f"/{'T' * 24}/api/state", "headers": headers, "server": server}

    assert guard.refusal(scope("192.168.1.5:8800", ("192.168.1.5", 8800))) is None  # --host 0.0.0.0, reached by IP
    assert guard.refusal(scope("192.168.1.5:8800", ("192.168.1.5", 8800), origin="http://192.168.1.5:8800")) is None
    assert guard.refusal(scope("[fe80::1]:8800", ("fe80::1", 8800))) is None
    assert guard.refusal(scope("192.168.1.6:8800", ("192.168.1.5", 8800))) == "unknown Host header"
    assert guard.refusal(scope("attacker.example:8800", ("192.168.1.5", 8800))) == "unknown Host header"
    assert guard.refusal(scope("192.168.1.5:8800", ("192.168.1.5", 8800), origin="http://attacker.example")) == "cross-origin request"


# -- the page's word, selection, options and export actions -------------------------------------------------


def post(client, state: dict, action: dict, **fields):
    return client.post("api/edit", json={"version": state["version"], "action": action, **fields})


def spoken_markers(state: dict) -> list[dict]:
    """Spoken markers that take room on the track, in start order."""
    return sorted((m for m in state["markers"] if m["active"] and m["reduction"] != "dropped" and m["duration"] > 0 and m["wordIndex"] >= 0),
                  key=lambda m: m["start"])


@pytest.fixture
def own(pristine, tmp_path):
    """An unedited copy of the line with a studio of its own: for the actions that make the track again."""
    import shutil

    folder = tmp_path / "own-shot"
    shutil.copytree(pristine, folder)
    with Studio(folder) as running, httpx.Client(base_url=running.url, timeout=120) as http:
        yield folder, http


def test_the_new_actions_are_strictly_typed_and_refused_with_4xx_writing_nothing(shot, client):
    state = client.get("api/state").json()
    names = [m["name"] for m in spoken_markers(state)[:2]]
    files = {name: (shot / name).read_bytes() for name in ("edits.usda", "track.usda")}
    cases = [
        ({"type": "retypeWord", "word": "2", "text": "palm"}, "word index"),
        ({"type": "retypeWord", "word": True, "text": "palm"}, "word index"),
        ({"type": "retypeWord", "word": -1, "text": "palm"}, "word index"),
        ({"type": "retypeWord", "word": 2}, "'text'"),
        ({"type": "retypeWord", "word": 2, "text": "x" * 500}, "at most 200"),
        ({"type": "retypeWord", "word": 2, "phonemes": 12}, "non-empty string"),
        ({"type": "moveWord", "word": 2}, "either a 'shift' or a 'start'"),
        ({"type": "moveWord", "word": 2, "shift": 0.01, "start": 0.5}, "either a 'shift' or a 'start'"),
        ({"type": "moveWord", "word": 2, "shift": "0.01"}, "finite number"),
        ({"type": "moveWord", "word": 2, "shift": 0.01, "trim": "yes"}, "true or false"),
        ({"type": "moveMarkers", "markers": names[0], "shift": 0.01}, "list of 1 to"),
        ({"type": "moveMarkers", "markers": [], "shift": 0.01}, "list of 1 to"),
        ({"type": "moveMarkers", "markers": [names[0], names[0]], "shift": 0.01}, "twice"),
        ({"type": "moveMarkers", "markers": [names[0], 3], "shift": 0.01}, "list of 1 to"),
        ({"type": "moveMarkers", "markers": names, "shift": float("nan")}, "finite number"),  # NaN: Python's JSON reads it
        ({"type": "shiftRange", "from": 1.0, "to": 0.5, "shift": 0.01}, "'to' after 'from'"),
        ({"type": "paste", "start": 0.5, "markers": {"viseme": "AA"}}, "list of 1 to"),
        ({"type": "paste", "start": 0.5, "markers": [{"offset": 0, "duration": 0.05}]}, "'viseme'"),
        ({"type": "paste", "start": 0.5, "markers": [{"viseme": "AA", "offset": "0", "duration": 0.05}]}, "'offset'"),
        ({"type": "paste", "start": 0.5, "markers": [{"viseme": "AA", "offset": 0, "duration": 0.05}], "trim": 0}, "true or false"),
        ({"type": "insert", "viseme": "AA", "start": 0.3, "duration": 0.1, "fit": "yes"}, "true or false"),
        ({"type": "options"}, "at least one of"),
        ({"type": "options", "reduction": 5}, "level 1 to 4"),
        ({"type": "options", "reduction": "2"}, "level 1 to 4"),
        ({"type": "options", "reduction": True}, "level 1 to 4"),
        ({"type": "options", "interpolation": "spline"}, "'interpolation' as one of"),
        ({"type": "options", "visemes": "../fd10"}, "'visemes' as one of"),
        ({"type": "options", "modifier": 1.5}, "within 0..1"),
    ]
    for action, message in cases:
        body = json.dumps({"version": state["version"], "action": action}, allow_nan=True)
        reply = client.post("api/edit", content=body, headers={"Content-Type": "application/json"})
        assert reply.status_code == 400, (action, reply.text)
        assert message in reply.json()["error"], (action, reply.json()["error"])
        assert {name: (shot / name).read_bytes() for name in files} == files, action
    for track in ("1", "-1", "x", "99999999"):
        assert client.get("api/state", params={"track": track}).status_code == 400
    for track in (1, "0", True, 0.5, -1):
        reply = post(client, state, {"type": "delete", "marker": names[0]}, track=track)
        assert reply.status_code == 400 and "track" in reply.json()["error"], (track, reply.text)
    assert {name: (shot / name).read_bytes() for name in files} == files


def test_several_markers_move_together_and_a_range_shifts(shot, client):
    state = client.get("api/state").json()
    first, second = spoken_markers(state)[2:4]
    reply = post(client, state, {"type": "moveMarkers", "markers": [first["name"], second["name"]], "shift": 0.012, "trim": True})
    assert reply.status_code == 200, reply.text
    listed = track_json(shot)
    assert listed[first["name"]]["start"] == pytest.approx(first["start"] + 0.012)
    assert listed[second["name"]]["start"] == pytest.approx(second["start"] + 0.012)
    assert reply.json()["history"]["undo"] >= 1
    state = reply.json()
    later = [m for m in spoken_markers(state) if m["start"] >= 1.0 and m["start"] < 1.4]
    reply = post(client, state, {"type": "shiftRange", "from": 1.0, "to": 1.4, "shift": -0.01, "trim": True})
    assert reply.status_code == 200, reply.text
    listed = track_json(shot)
    for marker in later:
        assert listed[marker["name"]]["start"] == pytest.approx(marker["start"] - 0.01)


def test_a_word_moves_with_its_markers(shot, client):
    state = client.get("api/state").json()
    word = state["words"][3]
    own = [m for m in state["markers"] if m["wordIndex"] == word["index"] and m["active"] and m["reduction"] != "dropped"]
    reply = post(client, state, {"type": "moveWord", "word": word["index"], "shift": 0.015, "trim": True})
    assert reply.status_code == 200, reply.text
    listed = track_json(shot)
    for marker in own:
        assert listed[marker["name"]]["start"] == pytest.approx(marker["start"] + 0.015)


def test_pasted_markers_keep_their_visemes_durations_intensities_and_offsets(shot, client):
    state = client.get("api/state").json()
    source = spoken_markers(state)[1:3]
    copied = [{"viseme": m["viseme"], "offset": m["start"] - source[0]["start"], "duration": m["duration"], "intensity": 0.7} for m in source]
    at = round(state["duration"] * 0.6, 3)
    before = {m["name"] for m in state["markers"]}
    reply = post(client, state, {"type": "paste", "start": at, "markers": copied, "trim": True})
    assert reply.status_code == 200, reply.text
    listed = track_json(shot)
    pasted = sorted((m for name, m in listed.items() if name not in before), key=lambda m: m["start"])
    assert [m["viseme"] for m in pasted] == [c["viseme"] for c in copied]
    assert [m["start"] - at for m in pasted] == pytest.approx([c["offset"] for c in copied], abs=1e-6)
    assert [m["duration"] for m in pasted] == pytest.approx([c["duration"] for c in copied], abs=1e-6)
    assert all(m["intensity"] == pytest.approx(0.7) and m["reduction"] == "inserted" for m in pasted)


def test_an_insert_fits_the_room_at_the_playhead(shot, client):
    state = client.get("api/state").json()
    host, neighbour = spoken_markers(state)[5:7]
    at = round(host["start"] + host["duration"] / 2, 3)
    asked = round(host["start"] + host["duration"] + neighbour["duration"] - at + 0.05, 3)  # would cover all of the neighbour
    covered = post(client, state, {"type": "insert", "viseme": "AA", "start": at, "duration": asked, "trim": True})
    assert covered.status_code == 400 and "cover all of" in covered.json()["error"]
    reply = post(client, state, {"type": "insert", "viseme": "AA", "start": at, "duration": asked, "trim": True, "fit": True})
    assert reply.status_code == 200, reply.text
    listed = track_json(shot)
    inserted = max((m for m in listed.values() if m["reduction"] == "inserted" and m["start"] == pytest.approx(at)), key=lambda m: m["name"])
    assert inserted["duration"] < asked
    assert listed[neighbour["name"]]["duration"] >= 0.01 - 1e-9
    inside = post(client, reply.json(), {"type": "insert", "viseme": "AA", "start": round(at + 0.002, 3), "duration": 0.1, "fit": True})
    assert inside.status_code == 400 and "no room" in inside.json()["error"]


def test_retyping_a_word_speaks_its_stretch_again(shot, client):
    state = client.get("api/state").json()
    word = next(w for w in state["words"] if w["word"].lower() == "palm")
    reply = post(client, state, {"type": "retypeWord", "word": word["index"], "text": "calm"})
    assert reply.status_code == 200, reply.text
    words = {w["index"]: w["word"] for w in reply.json()["words"]}
    assert "calm" in {w.lower() for w in words.values()} and "palm" not in {w.lower() for w in words.values()}
    assert "calm" in (shot / "edits.usda").read_text().lower()
    # spoken again into another dialogue file, which the page is sent (its waveform with the next full state)
    assert reply.json()["audio"] != state["audio"]
    assert client.get("api/state").json()["waveform"]["peaks"] != state["waveform"]["peaks"]
    undone = client.post("api/undo", json={"version": reply.json()["version"]})
    assert undone.status_code == 200 and undone.json()["audio"] == state["audio"]
    assert client.get("api/state").json()["waveform"]["peaks"] == state["waveform"]["peaks"]
    redone = client.post("api/redo", json={"version": undone.json()["version"]})
    assert redone.status_code == 200 and redone.json()["audio"] == reply.json()["audio"]


def test_the_options_are_derived_again_and_undo_puts_back_both_files(own):
    folder, http = own
    state = http.get("api/state").json()
    assert state["options"]["reduction"] == 3 and 2 in state["choices"]["reduction"]
    before = {name: (folder / name).read_bytes() for name in ("edits.usda", "track.usda")}
    stale = http.post("api/edit", json={"version": "0" * 64, "action": {"type": "options", "reduction": 1}})
    assert stale.status_code == 409 and {name: (folder / name).read_bytes() for name in before} == before
    reply = post(http, state, {"type": "options", "reduction": 1, "modifier": 0.8})
    assert reply.status_code == 200, reply.text
    after = {name: (folder / name).read_bytes() for name in ("edits.usda", "track.usda")}
    assert after["track.usda"] != before["track.usda"]
    assert reply.json()["options"]["reduction"] == 1 and reply.json()["options"]["modifier"] == pytest.approx(0.8)
    assert reply.json()["visemeSet"] == "fd16"
    undone = http.post("api/undo", json={"version": reply.json()["version"]})
    assert undone.status_code == 200, undone.text
    assert {name: (folder / name).read_bytes() for name in before} == before
    assert undone.json()["options"]["reduction"] == 3
    redone = http.post("api/redo", json={"version": undone.json()["version"]})
    assert redone.status_code == 200, redone.text
    assert {name: (folder / name).read_bytes() for name in after} == after
    assert_stage_valid(folder / "shot.usda")


def test_reloading_drops_the_history_on_both_sides(own):
    folder, http = own
    state = http.get("api/state").json()
    marker = movable(state)
    edited = post(http, state, {"type": "intensity", "marker": marker["name"], "value": 0.6})
    assert edited.json()["history"]["undo"] == 1
    reloaded = http.post("api/reload", json={"version": "stale"})
    assert reloaded.status_code == 200 and reloaded.json()["history"] == {"undo": 0, "redo": 0}
    undo = http.post("api/undo", json={"version": reloaded.json()["version"]})
    assert undo.status_code == 400 and "nothing to undo" in undo.json()["error"]


def test_messages_name_the_shot_not_its_folder_on_the_server(own):
    folder, http = own
    state = http.get("api/state").json()
    stale = http.post("api/edit", json={"version": "0" * 64, "action": {"type": "delete", "marker": movable(state)["name"]}})
    assert stale.status_code == 409
    message = stale.json()["error"]
    assert str(folder.parent) not in message and "/" not in message.replace("edits.usda", "")
    assert http.get("api/state", params={"track": "7"}).json()["error"] == "the studio has track 0; the request named track 7"


def test_every_export_format_downloads_and_nothing_is_written(own):
    from usdface.interchange import adapter

    shot, client = own
    state = client.get("api/state").json()
    listing = {p.name: p.stat().st_mtime_ns for p in shot.iterdir()}
    names = [f["name"] for f in state["exportFormats"]]
    assert {"rhubarb-tsv", "papagayo", "moho", "textgrid", "srt"} <= set(names)
    for name in names:
        reply = client.get("api/export", params={"format": name})
        assert reply.status_code == 200, (name, reply.text)
        assert reply.content == adapter(name).export_bytes(shot), name
        assert f'filename="{shot.name}{adapter(name).suffixes[0]}"' in reply.headers["content-disposition"]
    for bad in ("../track.usda", "/etc/passwd", "nope", "azure", ""):
        reply = client.get("api/export", params={"format": bad})
        assert reply.status_code == 400, (bad, reply.text)
    assert client.get("api/export").status_code == 400
    assert {p.name: p.stat().st_mtime_ns for p in shot.iterdir()} == listing


def test_several_shots_are_tracks_with_their_own_edits_and_history(shot, tmp_path):
    import shutil

    from usdface.errors import OptionError

    voices = [tmp_path / "alice", tmp_path / "bob"]
    for folder in voices:
        shutil.copytree(shot, folder)
    with pytest.raises(OptionError, match="twice"):
        Studio([voices[0], voices[0] / "shot.usda"])
    with Studio(voices) as running, httpx.Client(base_url=running.url, timeout=60) as http:
        first = http.get("api/state").json()
        second = http.get("api/state", params={"track": 1}).json()
        assert first["tracks"] == ["alice", "bob"] and (first["track"], second["track"]) == (0, 1)
        assert second["shot"] == "bob"
        assert http.get("api/audio", params={"track": 1}).status_code == 200
        untouched = (voices[0] / "edits.usda").read_bytes()
        marker = movable(second)
        reply = post(http, second, {"type": "delete", "marker": marker["name"]}, track=1)
        assert reply.status_code == 200 and reply.json()["track"] == 1
        assert not track_json(voices[1])[marker["name"]]["active"] and track_json(voices[0])[marker["name"]]["active"]
        assert (voices[0] / "edits.usda").read_bytes() == untouched
        assert http.post("api/undo", json={"version": first["version"], "track": 0}).json()["error"] == "nothing to undo"
        wrong = post(http, first, {"type": "restore", "marker": marker["name"]}, track=1)  # track 0's version sent for track 1
        assert wrong.status_code == 409
        assert post(http, first, {"type": "delete", "marker": marker["name"]}, track=2).status_code == 400
        for named in ("2", "\u00b2", "-1", "1.0", "x"):  # a superscript two is a digit to str.isdigit, not to int
            for route in ("api/state", "api/audio", "api/face.glb"):
                assert http.get(route, params={"track": named}).status_code == 400, (route, named)
        undone = http.post("api/undo", json={"version": reply.json()["version"], "track": 1})
        assert undone.status_code == 200 and track_json(voices[1])[marker["name"]]["active"]
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    same = [shutil.copytree(shot, tmp_path / side / "line") for side in ("a", "b")]
    with Studio(same) as running, httpx.Client(base_url=running.url, timeout=60) as http:
        assert http.get("api/state").json()["tracks"] == ["a/line", "b/line"]


def test_a_content_length_of_other_digits_is_refused(studio):
    """A superscript two is a digit to str.isdigit but not a number of bytes: 4xx, not 500."""
    head = (f"POST /{studio.token}/api/edit HTTP/1.1\r\nHost: localhost:{studio.port}\r\nContent-Type: application/json\r\n"
            "Content-Length: \u00b2\r\n\r\n")
    with socket.create_connection(("127.0.0.1", studio.port), timeout=60) as sock:
        sock.sendall(head.encode("latin-1"))
        answer = sock.recv(4096).decode("latin-1")
    assert answer.startswith("HTTP/1.1 4"), answer


def test_a_paste_carries_a_bounded_number_of_markers(shot, client):
    from usdface.studio.actions import MAX_PASTE

    state = client.get("api/state").json()
    before = (shot / "edits.usda").read_bytes()
    copied = [{"viseme": "AA", "offset": 0.0, "duration": 0.05}] * (MAX_PASTE + 1)
    reply = post(client, state, {"type": "paste", "start": 0.1, "markers": copied})
    assert reply.status_code == 400 and str(MAX_PASTE) in reply.json()["error"]
    assert (shot / "edits.usda").read_bytes() == before


def test_markers_carry_their_confidence_and_the_flag(shot, client):
    from usdface.speech.confidence import needs_review

    state = client.get("api/state").json()
    assert all(isinstance(m["confidence"], float) and m["flagged"] == (m["active"] and m["wordIndex"] >= 0 and needs_review(m["confidence"]))
               for m in state["markers"])
