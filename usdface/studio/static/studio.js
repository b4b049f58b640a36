// usdface studio: the Viseme Track timeline, its edits, playback and the face preview.
import { Preview } from "./preview.js";

const $ = (id) => document.getElementById(id);
const EDGE_PX = 6;
const S = {
  state: null, weights: null, pps: 400, time: 0, playing: false, clockOrigin: 0,
  selected: null, drag: null, scrubbing: false, rendered: null, busy: false, audio: new Audio(), audioReady: false, preview: null,
  lastEdit: null, message: "", sequence: 0,
};

// ---------------------------------------------------------------- server
async function api(path, body) {
  const init = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  };
  const response = await fetch(`api/${path}`, init);
  const data = await response.json();
  return { status: response.status, data };
}

function decodeWeights(state) {
  const bytes = Uint8Array.from(atob(state.weights), (c) => c.charCodeAt(0));
  return new Float32Array(bytes.buffer);
}

function adopt(state) {
  if (!state.waveform) state.waveform = S.state.waveform;  // sent once, with the first state
  S.state = state;
  S.weights = decodeWeights(state);
  if (S.preview) S.preview.setWeights(state.channels, S.weights, state.frames);
  if (S.selected && !findMarker(S.selected) && !findKey(S.selected)) S.selected = null;
  $("undo").disabled = state.history.undo === 0;
  $("redo").disabled = state.history.redo === 0;
  showLanguage(state.language);
  render();
}

// The words are in the shot's language (right to left for Arabic, Hebrew, Persian, Urdu ...), the phones in
// ARPAbet (English) or IPA; time still runs left to right, so only the text inside each block changes direction.
function showLanguage(language) {
  const lang = language || { code: "en-us", name: "English", rtl: false, phonesLang: "en-us" };
  const words = $("row-words");
  words.lang = lang.code;
  words.dir = lang.rtl ? "rtl" : "ltr";
  $("row-phonemes").lang = lang.phonesLang;
  $("marker-info").lang = lang.code;
  const label = document.querySelector(".label.words");
  label.textContent = lang.code === "en-us" ? "words" : `words \u00b7 ${lang.code}`;
  label.title = `words in ${lang.name}${lang.rtl ? " (right to left)" : ""}`;
}

function say(text, error = false) {
  S.message = text;
  $("message").textContent = text;
  $("message").classList.toggle("error", error);
}

async function send(path, body, label) {
  if (S.busy) return;
  S.busy = true;
  const began = performance.now();
  try {
    const { status, data } = await api(path, { version: S.state.version, ...body });
    if (status === 200) {
      adopt(data);
      $("conflict").hidden = true;
      await new Promise((resolve) => requestAnimationFrame(() => { drawFace(); resolve(); }));
      const ms = performance.now() - began;
      S.lastEdit = { seq: ++S.sequence, status, version: data.version, ms, label };
      say(`saved: ${label} (${ms.toFixed(0)} ms)`);
    } else {
      if (status === 409) $("conflict").hidden = false;
      S.lastEdit = { seq: ++S.sequence, status, error: data.error, label };
      say(data.error || `refused (${status})`, true);
      render();
    }
  } catch (error) {
    S.lastEdit = { seq: ++S.sequence, status: 0, error: String(error), label };
    say(`the studio server did not answer: ${error}`, true);
  } finally {
    S.busy = false;
  }
}

const edit = (action, label) => send("edit", { action }, label);

async function reload() {
  const { status, data } = await api("state");
  if (status !== 200) { say(data.error, true); return; }
  adopt(data);
  $("conflict").hidden = true;
  say("reloaded from disk");
}

// ---------------------------------------------------------------- time
const fps = () => S.state.fps;
const lastFrame = () => S.state.frames - 1;
const frameOf = (t) => Math.min(lastFrame(), Math.max(0, Math.round(t * fps())));

function seek(t) {
  S.time = Math.min(Math.max(0, t), lastFrame() / fps());
  if (S.audioReady) S.audio.currentTime = S.time;
  S.clockOrigin = performance.now() - S.time * 1000;
  drawPlayhead();
}

async function togglePlay() {
  if (S.playing) {
    S.playing = false;
    S.audio.pause();
    return;
  }
  if (S.time >= lastFrame() / fps()) seek(0);
  S.playing = true;
  S.clockOrigin = performance.now() - S.time * 1000;
  S.audioClock = false;
  if (S.audioReady) {
    S.audio.currentTime = S.time;
    try { await S.audio.play(); S.audioClock = true; } catch (error) { say(`audio cannot play here (${error.name}); the face plays on its own clock`); }
  }
}

function tick() {
  if (S.state) {
    if (S.playing) {
      S.time = S.audioClock && !S.audio.paused ? S.audio.currentTime : (performance.now() - S.clockOrigin) / 1000;
      if (S.time >= lastFrame() / fps()) { S.time = lastFrame() / fps(); S.playing = false; S.audio.pause(); }
      followPlayhead();
    }
    drawPlayhead();
    drawFace();
  }
  requestAnimationFrame(tick);
}

function drawFace() {
  if (S.preview && S.weights) S.preview.show(S.time * fps());
}

// ---------------------------------------------------------------- drawing
const x = (t) => t * S.pps;
const content = () => $("content");

function render() {
  if (!S.state) return;
  content().style.width = `${Math.ceil(x(S.state.duration)) + 40}px`;
  renderRows();
  renderInspector();
  drawCanvases();
  drawPlayhead();
}

// Blocks are made for the visible part of the timeline and one screen either side;
// scrolling past that range makes them again.
function renderRows() {
  const { left, width } = visibleRange();
  const range = { from: (left - width) / S.pps, to: (left + 2 * width) / S.pps };
  S.rendered = range;
  const near = (start, duration) => start + duration >= range.from && start <= range.to;
  renderWords(near);
  renderPhonemes(near);
  renderMarkers(near);
  renderKeys(near);
}

function onScroll() {
  const { left, width } = visibleRange();
  if (S.rendered && (left / S.pps < S.rendered.from || (left + width) / S.pps > S.rendered.to)) renderRows();
  drawCanvases();
}

// Rows are built as one HTML string each (long lines have thousands of blocks);
// dragging is handled by one listener per row (see bindControls).
function block(start, duration, html, classes, title, name = "") {
  const data = name ? ` data-name="${esc(name)}"` : "";
  return `<div class="block ${classes}"${data} title="${esc(title)}" style="left:${x(start)}px;width:${Math.max(2, x(duration) - 1)}px">${html}</div>`;
}

const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);

function renderWords(near) {
  $("row-words").innerHTML = S.state.words.filter((w) => near(w.start, w.end - w.start)).map((w) => block(w.start, w.end - w.start, esc(w.word), "word", `word ${w.index}: ${w.word}`)).join("");
}

function renderPhonemes(near) {
  // Phonemes merged into one marker have no times of their own: they share its span evenly.
  const html = [];
  for (const m of S.state.markers) {
    if (!m.active || m.phonemes.length === 0 || !near(m.start, m.duration)) continue;
    const share = m.duration / m.phonemes.length;
    m.phonemes.forEach((p, i) => html.push(block(m.start + i * share, share, esc(p), "phoneme", `${p} (${m.name})`)));
  }
  $("row-phonemes").innerHTML = html.join("");
}

const klass = (viseme) => (S.state.visemes.find((v) => v.name === viseme) || { klass: "silence" }).klass;

function renderMarkers(near) {
  $("row-visemes").innerHTML = S.state.markers.filter((m) => near(m.start, m.duration)).map((m) => {
    const classes = ["marker", `klass-${klass(m.viseme)}`];
    if (!m.active) classes.push("deleted");
    if (m.reduction === "dropped") classes.push("dropped");
    if (m.edited) classes.push("edited");
    if (S.selected === m.name) classes.push("selected");
    const why = m.reduction === "dropped" ? `dropped: ${m.reason}` : m.reason;
    const title = `${m.name}: ${m.viseme} [${m.phonemes.join(" ")}] ${m.start.toFixed(3)} s + ${m.duration.toFixed(3)} s` +
      `${m.active ? "" : " (deleted)"}${why ? ` \u2014 ${why}` : ""}${m.edited ? " (edited)" : ""}`;
    const label = `<span class="vis">${esc(m.viseme)}</span><span class="ph">${esc(m.phonemes.join(" "))}</span>` +
      (m.reduction === "dropped" ? `<span class="why">${esc(m.reason)}</span>` : "");
    return block(m.start, m.duration, label, classes.join(" "), title, m.name);
  }).join("");
}

function renderKeys(near) {
  $("row-expressions").innerHTML = S.state.expressions.filter((k) => near(k.start, k.duration)).map((k) => {
    const classes = ["key", k.expression, k.origin, S.selected === k.name ? "selected" : ""].join(" ");
    return block(k.start, k.duration, esc(k.expression), classes, `${k.name}: ${k.expression} weight ${k.weight} (${k.origin})`, k.name);
  }).join("");
}

function visibleRange() {
  const scroller = $("scroller");
  return { left: scroller.scrollLeft, width: scroller.clientWidth };
}

function prepareCanvas(canvas, left, width) {
  const ratio = window.devicePixelRatio || 1;
  canvas.style.left = `${left}px`;
  canvas.style.width = `${width}px`;
  canvas.width = Math.round(width * ratio);
  canvas.height = Math.round(canvas.clientHeight * ratio);
  const g = canvas.getContext("2d");
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  g.clearRect(0, 0, width, canvas.clientHeight);
  return g;
}

function drawCanvases() {
  const { left, width } = visibleRange();
  const t0 = left / S.pps;
  const t1 = (left + width) / S.pps;
  // ruler: seconds on top, frames below
  const ruler = $("ruler");
  const g = prepareCanvas(ruler, left, width);
  g.fillStyle = "#2f333a"; g.fillRect(0, 0, width, 30);
  const steps = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 30, 60];
  const step = steps.find((s) => s * S.pps >= 60) || 60;
  g.fillStyle = "#c8ccd4"; g.strokeStyle = "#6b7280"; g.font = "10px system-ui"; g.lineWidth = 1;
  for (let t = Math.floor(t0 / step) * step; t <= t1; t += step) {
    const px = x(t) - left;
    g.beginPath(); g.moveTo(px + 0.5, 0); g.lineTo(px + 0.5, 30); g.stroke();
    g.fillText(`${+t.toFixed(2)} s`, px + 3, 11);
  }
  const frameStep = [1, 2, 5, 10, 25, 50, 100, 250].find((n) => (n / fps()) * S.pps >= 40) || 500;
  g.fillStyle = "#8a8f98";
  for (let f = Math.floor((t0 * fps()) / frameStep) * frameStep; f / fps() <= t1; f += frameStep) {
    const px = x(f / fps()) - left;
    g.fillRect(px, 22, 1, 8);
    g.fillText(`${f}`, px + 2, 27);
  }
  // waveform
  const wave = $("wave");
  const w = prepareCanvas(wave, left, width);
  w.fillStyle = "#20242a"; w.fillRect(0, 0, width, 60);
  const { rate, peaks } = S.state.waveform;
  w.fillStyle = "#5fa8d3";
  for (let px = 0; px < width; px++) {
    const a = Math.floor(((left + px) / S.pps) * rate);
    const b = Math.max(a + 1, Math.floor(((left + px + 1) / S.pps) * rate));
    let peak = 0;
    for (let i = a; i < b && i < peaks.length; i++) peak = Math.max(peak, peaks[i]);
    const h = (peak / 255) * 28;
    w.fillRect(px, 30 - h, 1, Math.max(1, 2 * h));
  }
}

function drawPlayhead() {
  if (!S.state) return;
  $("playhead").style.left = `${x(S.time)}px`;
  $("clock").textContent = `${S.time.toFixed(3)} s \u00b7 frame ${frameOf(S.time)}`;
  $("play").innerHTML = S.playing ? "&#10074;&#10074; Pause" : "&#9654; Play";
}

function followPlayhead() {
  const scroller = $("scroller");
  const px = x(S.time);
  if (px < scroller.scrollLeft || px > scroller.scrollLeft + scroller.clientWidth - 20) {
    scroller.scrollLeft = Math.max(0, px - 40);
  }
}

// ---------------------------------------------------------------- inspector
const findMarker = (name) => S.state.markers.find((m) => m.name === name);
const findKey = (name) => S.state.expressions.find((k) => k.name === name);

function fillSelect(select, names) {
  if (select.options.length === names.length) return;
  select.replaceChildren(...names.map((n) => new Option(n, n)));
}

function renderInspector() {
  const names = S.state.visemes.map((v) => v.name);
  fillSelect($("viseme-select"), names);
  fillSelect($("insert-viseme"), names);
  fillSelect($("expression-select"), S.state.expressionNames);
  const m = S.selected && findMarker(S.selected);
  $("marker-controls").hidden = !m;
  if (!m) {
    const k = S.selected && findKey(S.selected);
    $("marker-info").innerHTML = k ? `<b>${esc(k.name)}</b>: ${esc(k.expression)} ${k.start.toFixed(3)} s + ${k.duration.toFixed(3)} s, weight ${k.weight} (${k.origin}); Delete removes it`
      : "Click a block on the viseme row.";
    return;
  }
  const lang = S.state.language || { code: "en-us", rtl: false, phonesLang: "en-us" };
  const phones = `<bdi lang="${esc(lang.phonesLang)}" class="ipa">${esc(m.phonemes.join(" "))}</bdi>`;
  const word = `<bdi lang="${esc(lang.code)}" dir="${lang.rtl ? "rtl" : "auto"}" class="script">${esc(m.word)}</bdi>`;
  $("marker-info").innerHTML = `<b>${esc(m.name)}</b> ${esc(m.viseme)} [${phones}] word \u201c${word}\u201d<br>` +
    `${m.start.toFixed(3)} s + ${m.duration.toFixed(3)} s \u00b7 ${esc(m.reduction)}${m.active ? "" : " \u00b7 deleted"}${m.edited ? " \u00b7 edited" : ""}` +
    (m.reason ? `<br><span class="reason">${esc(m.reason)}</span>` : "");
  $("viseme-select").value = m.viseme;
  $("intensity").value = m.intensity;
  $("intensity-value").textContent = m.intensity.toFixed(2);
  $("delete").disabled = !m.active;
  $("restore").disabled = m.active && m.reduction !== "dropped";
}

// ---------------------------------------------------------------- dragging
function beginDrag(event, selector, find, kind) {
  const el = event.target.closest(selector);
  const item = el && find(el.dataset.name);
  if (!item || event.button !== 0) return;
  event.preventDefault();
  event.stopPropagation();
  if (document.activeElement && document.activeElement !== document.body) document.activeElement.blur();
  S.selected = item.name;
  const offset = event.clientX - el.getBoundingClientRect().left;
  const width = el.getBoundingClientRect().width;
  const mode = offset <= EDGE_PX ? "start" : offset >= width - EDGE_PX ? "end" : "move";
  S.drag = { el, item, kind, mode, x0: event.clientX, moved: false };
  renderMarkersSelection();
}

function renderMarkersSelection() {
  for (const el of document.querySelectorAll(".marker, .key")) el.classList.toggle("selected", el.dataset.name === S.selected);
  renderInspector();
}

function dragTimes(d, event) {
  const dt = (event.clientX - d.x0) / S.pps;
  const start = d.item.start, end = d.item.start + d.item.duration;
  const round = (t) => Math.round(t * 1000) / 1000;
  const shortest = 0.01;  // the shortest duration an edit takes (MIN_DURATION_S in usdface/usd/edits.py)
  if (d.mode === "move") return { start: round(Math.max(0, start + dt)), duration: d.item.duration };
  if (d.mode === "start") { const s = round(Math.min(end - shortest, Math.max(0, start + dt))); return { start: s, duration: end - s }; }
  return { start, duration: round(Math.max(shortest, d.item.duration + dt)) };
}

window.addEventListener("mousemove", (event) => {
  if (S.scrubbing) { seekFromCanvas(event); return; }
  const d = S.drag;
  if (!d) return;
  if (Math.abs(event.clientX - d.x0) > 2) d.moved = true;
  if (!d.moved) return;
  const { start, duration } = dragTimes(d, event);
  d.el.style.left = `${x(start)}px`;
  d.el.style.width = `${Math.max(2, x(duration) - 1)}px`;
});

window.addEventListener("mouseup", (event) => {
  S.scrubbing = false;
  const d = S.drag;
  if (!d) return;
  S.drag = null;
  if (!d.moved) return;
  const { start, duration } = dragTimes(d, event);
  const action = d.kind === "marker" ? { type: "retime", marker: d.item.name, trim: $("trim").checked }
    : { type: "moveExpression", key: d.item.name };
  if (d.mode !== "end") action.start = start;
  if (d.mode !== "move") action.duration = duration;
  edit(action, `${d.mode === "move" ? "move" : "retime"} ${d.item.name}`);
});

// ---------------------------------------------------------------- controls
function seekFromCanvas(event) {
  const rect = $("scroller").getBoundingClientRect();
  seek((event.clientX - rect.left + $("scroller").scrollLeft) / S.pps);
  drawFace();
}

function zoom(factor) {
  const scroller = $("scroller");
  const centre = (scroller.scrollLeft + scroller.clientWidth / 2) / S.pps;
  S.pps = Math.min(4000, Math.max(20, S.pps * factor));
  render();
  scroller.scrollLeft = Math.max(0, centre * S.pps - scroller.clientWidth / 2);
  renderRows();
  drawCanvases();
}

function deleteSelected() {
  const m = S.selected && findMarker(S.selected);
  if (m && m.active) edit({ type: "delete", marker: m.name }, `delete ${m.name}`);
  const k = !m && S.selected && findKey(S.selected);
  if (k) edit({ type: "deleteExpression", key: k.name }, `delete ${k.name}`);
}

function bindControls() {
  $("play").onclick = togglePlay;
  $("zoom-in").onclick = () => zoom(1.5);
  $("zoom-out").onclick = () => zoom(1 / 1.5);
  $("undo").onclick = () => send("undo", {}, "undo");
  $("redo").onclick = () => send("redo", {}, "redo");
  $("reload").onclick = reload;
  // click to seek; hold and drag to scrub (the face follows the playhead)
  const scrub = (event) => { if (event.button !== 0) return; event.preventDefault(); S.scrubbing = true; seekFromCanvas(event); };
  $("ruler").addEventListener("mousedown", scrub);
  $("wave").addEventListener("mousedown", scrub);
  $("scroller").addEventListener("scroll", onScroll);
  $("scroller").addEventListener("wheel", (event) => {
    if (event.ctrlKey) { event.preventDefault(); zoom(event.deltaY < 0 ? 1.25 : 0.8); }
  }, { passive: false });
  $("row-visemes").addEventListener("mousedown", (event) => beginDrag(event, ".marker", findMarker, "marker"));
  $("row-expressions").addEventListener("mousedown", (event) => beginDrag(event, ".key", findKey, "key"));
  $("delete").onclick = deleteSelected;
  $("restore").onclick = () => edit({ type: "restore", marker: S.selected }, `restore ${S.selected}`);
  // A menu, slider or checkbox gives the keyboard back once used: otherwise the arrows
  // would change the viseme again instead of stepping a frame, and space would flip "trim".
  $("viseme-select").onchange = (e) => { e.target.blur(); edit({ type: "replace", marker: S.selected, viseme: e.target.value }, `replace ${S.selected}`); };
  $("intensity").oninput = (e) => { $("intensity-value").textContent = (+e.target.value).toFixed(2); };
  $("intensity").onchange = (e) => { e.target.blur(); edit({ type: "intensity", marker: S.selected, value: +e.target.value }, `intensity of ${S.selected}`); };
  $("trim").onchange = (e) => e.target.blur();
  for (const button of document.querySelectorAll("button")) button.addEventListener("click", () => button.blur());
  $("insert").onclick = () => edit({
    type: "insert", viseme: $("insert-viseme").value, start: Math.round(S.time * 1000) / 1000,
    duration: +$("insert-duration").value, trim: $("trim").checked,
  }, `insert ${$("insert-viseme").value}`);
  $("add-expression").onclick = () => edit({
    type: "expression", expression: $("expression-select").value, start: Math.round(S.time * 1000) / 1000,
    duration: +$("expression-duration").value,
  }, `add ${$("expression-select").value}`);
  for (const button of document.querySelectorAll("[data-camera]")) button.onclick = () => S.preview && S.preview.camera(button.dataset.camera);
  window.addEventListener("keydown", (event) => {
    if (event.target.closest("input, select")) return;
    const mod = event.ctrlKey || event.metaKey;
    if (event.code === "Space") { event.preventDefault(); togglePlay(); }
    else if (event.key === "ArrowRight" || event.key === "ArrowLeft") {
      event.preventDefault();
      S.playing = false; S.audio.pause();
      seek((frameOf(S.time) + (event.key === "ArrowRight" ? 1 : -1)) / fps());
    } else if (event.key === "Delete" || event.key === "Backspace") { event.preventDefault(); deleteSelected(); }
    else if (mod && event.key.toLowerCase() === "z") { event.preventDefault(); send(event.shiftKey ? "redo" : "undo", {}, event.shiftKey ? "redo" : "undo"); }
    else if (mod && event.key.toLowerCase() === "y") { event.preventDefault(); send("redo", {}, "redo"); }
  });
}

async function loadAudio() {
  const response = await fetch("api/audio");
  if (!response.ok) { say("the shot has no audio file"); return; }
  S.audio.src = URL.createObjectURL(await response.blob());
  S.audio.preload = "auto";
  S.audioReady = true;
}

async function loadFace() {
  try {
    S.preview = new Preview($("face"));
    await S.preview.load("api/face.glb");
    S.preview.setWeights(S.state.channels, S.weights, S.state.frames);
    $("face-status").textContent = S.preview.summary();
  } catch (error) {
    $("face-status").textContent = `no 3D preview: ${error.message || error}`;
    S.preview = null;
  }
}

async function main() {
  bindControls();
  const { status, data } = await api("state");
  if (status !== 200) { say(data.error, true); return; }
  $("shot-name").textContent = data.shot;
  document.title = `${data.shot} \u2014 usdface studio`;
  adopt(data);
  const notes = [];
  if (data.animationLayers && data.animationLayers.length) {
    notes.push(`the face plays ${data.animationLayers.join(", ")} (sublayered in edits.usda over the bake): track edits are saved but do not show until that layer is removed`);
  }
  if (data.orphans && data.orphans.length) {
    notes.push(`${data.orphans.length} edit(s) in edits.usda name markers the track no longer has (kept, not shown): ${data.orphans.map((p) => p.split("/").pop()).join(", ")}`);
  }
  if (notes.length) say(notes.join("; "));
  await Promise.all([loadAudio(), loadFace()]);
  requestAnimationFrame(tick);
  window.usdfaceStudio.ready = true;
}

// What the page exposes for scripting and tests: state, the clock and the last edit.
window.usdfaceStudio = {
  ready: false,
  get state() { return S.state; },
  get time() { return S.time; },
  get frame() { return S.state ? frameOf(S.time) : 0; },
  get lastEdit() { return S.lastEdit; },
  get message() { return S.message; },
  get preview() { return S.preview; },
  get pixelsPerSecond() { return S.pps; },
  seekFrame(frame) { seek(frame / fps()); drawFace(); },
  play: togglePlay,
  get playing() { return S.playing; },
};

main();
