// usdface studio: the Viseme Track timeline of one shot or of several (one lane group per voice), its edits,
// playback, scrubbing with sound and the face preview of the selected track.
import { Preview } from "./preview.js";

const $ = (id) => document.getElementById(id);
const EDGE_PX = 6;
const SHORTEST = 0.01;  // the shortest duration an edit takes (MIN_DURATION_S in usdface/usd/edits.py)
const GRAIN_S = 0.07;  // the stretch of dialogue played under the playhead while scrubbing
const RAMP_S = 0.006;  // its fade in and out, so grains do not click
// Heights of a lane group's parts, top to bottom (the title only when several tracks are open).
const PARTS = [["wave", "audio", 60], ["words", "words", 24], ["phonemes", "phonemes", 24], ["visemes", "visemes", 58], ["expressions", "expressions", 30]];
const TITLE_H = 18;
const RULER_H = 30;

const S = {
  tracks: [], track: 0, pps: 400, time: 0, playing: false, clockOrigin: 0, audioClock: false,
  selection: new Set(), primary: null, key: null, word: null, drag: null, band: null, scrubbing: false,
  rendered: null, busy: false, preview: null, lastEdit: null, message: "", sequence: 0, conflictTrack: null,
  clipboard: [], audioContext: null, grains: 0, lastGrain: null, grainAt: -1e9,
};
const cur = () => S.tracks[S.track];
const st = () => cur().state;

// ---------------------------------------------------------------- server
async function api(path, body) {
  const init = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body),
  };
  const response = await fetch(`api/${path}`, init);
  const data = await response.json();
  return { status: response.status, data };
}

// The weights come as base64 of little-endian float32: a plain loop over the decoded string is several times
// quicker than Uint8Array.from with a function per byte (a 65 s line has over half a megabyte of them).
function decodeWeights(state) {
  const text = atob(state.weights);
  const bytes = new Uint8Array(text.length);
  for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
  return new Float32Array(bytes.buffer);
}

function adopt(state) {
  const track = S.tracks[state.track];
  const before = track.state;
  if (!state.waveform) state.waveform = before ? before.waveform : { rate: 200, peaks: [] };  // sent with the first state
  track.state = state;
  if (before && before.audio !== state.audio) newAudio(track, state.track);  // a word spoken again: another dialogue file
  track.weights = decodeWeights(state);
  if (state.track === S.track) {
    if (S.preview) S.preview.setWeights(state.channels, track.weights, state.frames);
    const names = new Set(state.markers.map((m) => m.name));
    S.selection = new Set([...S.selection].filter((n) => names.has(n)));
    if (S.primary && !names.has(S.primary)) S.primary = null;
    if (S.key && !state.expressions.some((k) => k.name === S.key)) S.key = null;
    if (S.word !== null && !state.words.some((w) => w.index === S.word)) S.word = null;
    showTrack();
  }
  render();
}

// The buttons, menus and labels that follow the selected track.
function showTrack() {
  const state = st();
  $("undo").disabled = state.history.undo === 0;
  $("redo").disabled = state.history.redo === 0;
  showLanguage(state.language);
  for (const lane of document.querySelectorAll(".lane")) lane.classList.toggle("current", +lane.dataset.track === S.track);
  for (const label of document.querySelectorAll(".label.title")) label.classList.toggle("current", +label.dataset.track === S.track);
}

// The words are in the shot's language (right to left for Arabic, Hebrew, Persian, Urdu ...), the phones in
// ARPAbet (English) or IPA; time still runs left to right, so only the text inside each block changes direction.
function showLanguage(language) {
  const fallback = { code: "en-us", name: "English", rtl: false, phonesLang: "en-us" };
  for (const track of S.tracks) {
    if (!track.state || !track.rows) continue;
    const lang = track.state.language || fallback;
    const words = track.rows.words;
    words.lang = lang.code;
    words.dir = lang.rtl ? "rtl" : "ltr";
    track.rows.phonemes.lang = lang.phonesLang;
    const label = track.labels.words;
    label.textContent = lang.code === "en-us" ? "words" : `words \u00b7 ${lang.code}`;
    label.title = `words in ${lang.name}${lang.rtl ? " (right to left)" : ""}`;
  }
  $("marker-info").lang = (language || fallback).code;
}

// One line in the header: the full text is the tooltip, and a click on it shows it all.
function say(text, error = false) {
  S.message = text;
  const message = $("message");
  message.textContent = text;
  message.title = text;
  message.classList.toggle("error", error);
  message.classList.remove("open");
}

// One change on one track; resolves to the reply's status (0 when the server did not answer).
async function send(path, body, label, track = S.track) {
  if (S.busy) return 0;
  S.busy = true;
  const began = performance.now();
  const slow = setTimeout(() => say(`${label}\u2026`), 300);  // a retype or a new derivation takes a moment
  try {
    const version = S.tracks[track].state.version;
    const { status, data } = await api(path, { version, track, ...body });
    const answered = performance.now();
    if (status === 200) {
      adopt(data);
      $("conflict").hidden = true;
      const adopted = performance.now();
      await new Promise((resolve) => requestAnimationFrame(() => { drawFace(); resolve(); }));
      const ms = performance.now() - began;
      // where the time went: the request and its JSON, taking the state in (weights, rows), the frame drawn
      const phases = { request: answered - began, adopt: adopted - answered, draw: performance.now() - adopted };
      S.lastEdit = { seq: ++S.sequence, status, version: data.version, ms, label, track, phases };
      say(data.notice ? `saved: ${label} (${ms.toFixed(0)} ms); ${data.notice}` : `saved: ${label} (${ms.toFixed(0)} ms)`);
    } else {
      if (status === 409) { $("conflict").hidden = false; S.conflictTrack = track; }
      S.lastEdit = { seq: ++S.sequence, status, error: data.error, label, track };
      say(data.error || `refused (${status})`, true);
      render();
    }
    return status;
  } catch (error) {
    S.lastEdit = { seq: ++S.sequence, status: 0, error: String(error), label, track };
    say(`the studio server did not answer: ${error}`, true);
    return 0;
  } finally {
    clearTimeout(slow);
    S.busy = false;
  }
}

const edit = (action, label, track = S.track) => send("edit", { action }, label, track);

// Reload the track from disk: the server drops its undo history for it, and the page its selection.
async function reload() {
  const track = S.conflictTrack ?? S.track;
  const { status, data } = await api("reload", { version: S.tracks[track].state.version, track });
  if (status !== 200) { say(data.error, true); return; }
  adopt(data);
  S.conflictTrack = null;
  $("conflict").hidden = true;
  say("reloaded from disk; the undo history from before was dropped");
}

// ---------------------------------------------------------------- time
const fps = () => st().fps;
const lastFrame = () => st().frames - 1;
const frameOf = (t) => Math.min(lastFrame(), Math.max(0, Math.round(t * fps())));
const lineEnd = () => Math.max(...S.tracks.map((t) => (t.state ? t.state.duration : 0)));
const endTime = () => Math.max(lineEnd(), ...S.tracks.map((t) => (t.state ? (t.state.frames - 1) / t.state.fps : 0)));
// A time a drag lands on: a frame of the selected track with "snap to frames", else a millisecond.
const snapped = (t) => ($("snap").checked ? Math.round(t * fps()) / fps() : Math.round(t * 1000) / 1000);

function seek(t) {
  S.time = Math.min(Math.max(0, t), endTime());
  for (const track of S.tracks) if (track.audioReady) track.audio.currentTime = Math.min(S.time, track.audio.duration || S.time);
  S.clockOrigin = performance.now() - S.time * 1000;
  drawPlayhead();
}

async function togglePlay() {
  if (S.playing) {
    S.playing = false;
    for (const track of S.tracks) track.audio.pause();
    return;
  }
  if (S.time >= endTime()) seek(0);
  S.playing = true;
  S.clockOrigin = performance.now() - S.time * 1000;
  S.audioClock = false;
  for (const track of S.tracks) {
    if (!track.audioReady || S.time >= (track.audio.duration || 0)) continue;
    track.audio.currentTime = S.time;
    try {
      await track.audio.play();
      if (track === cur()) S.audioClock = true;
    } catch (error) { say(`audio cannot play here (${error.name}); the face plays on its own clock`); }
  }
}

function tick() {
  if (cur() && cur().state) {
    if (S.playing) {
      const audio = cur().audio;
      S.time = S.audioClock && !audio.paused ? audio.currentTime : (performance.now() - S.clockOrigin) / 1000;
      if (S.time >= endTime()) { S.time = endTime(); S.playing = false; for (const track of S.tracks) track.audio.pause(); }
      followPlayhead();
    }
    drawPlayhead();
    drawFace();
  }
  requestAnimationFrame(tick);
}

function drawFace() {
  if (S.preview && cur().weights) S.preview.show(S.time * fps());
}

// A short grain of the selected track's dialogue under the playhead (Web Audio), at most one per grain's length.
function grain(t) {
  const buffer = cur().buffer;
  const now = performance.now();
  if (!buffer || S.playing || now - S.grainAt < GRAIN_S * 800) return;
  S.grainAt = now;
  const context = S.audioContext;
  if (context.state === "suspended") context.resume();
  const offset = Math.min(Math.max(0, t), Math.max(0, buffer.duration - GRAIN_S));
  const source = context.createBufferSource();
  source.buffer = buffer;
  const gain = context.createGain();
  const at = context.currentTime;
  gain.gain.setValueAtTime(0, at);
  gain.gain.linearRampToValueAtTime(1, at + RAMP_S);
  gain.gain.setValueAtTime(1, at + GRAIN_S - RAMP_S);
  gain.gain.linearRampToValueAtTime(0, at + GRAIN_S);
  source.connect(gain).connect(context.destination);
  source.start(at, offset, GRAIN_S);
  S.grains += 1;
  S.lastGrain = { offset, duration: GRAIN_S, track: S.track };
}

// ---------------------------------------------------------------- lanes
const laneTop = (i) => i * laneHeight();
const laneHeight = () => (S.tracks.length > 1 ? TITLE_H : 0) + PARTS.reduce((h, [, , height]) => h + height, 0);

// One lane group per track (its waveform and rows), and the labels column beside them.
function buildLanes() {
  const several = S.tracks.length > 1;
  const labels = [`<div class="label ruler" style="height:${RULER_H}px">time</div>`];
  const lanes = [];
  S.tracks.forEach((track, i) => {
    let top = 0;
    const parts = [];
    if (several) {
      labels.push(`<div class="label title" data-track="${i}" style="height:${TITLE_H}px" title="track ${i}: ${esc(track.name)}">${i + 1} \u00b7 ${esc(track.name)}</div>`);
      parts.push(`<div class="lane-title"></div>`);
      top = TITLE_H;
    }
    for (const [part, label, height] of PARTS) {
      labels.push(`<div class="label ${part}" data-track="${i}" style="height:${height}px">${label}</div>`);
      parts.push(part === "wave" ? `<canvas class="wave" style="top:${top}px"></canvas>` : `<div class="row ${part}" style="top:${top}px;height:${height}px"></div>`);
      top += height;
    }
    lanes.push(`<div class="lane" id="lane-${i}" data-track="${i}" style="top:${laneTop(i)}px;height:${laneHeight()}px">${parts.join("")}</div>`);
  });
  $("labels").innerHTML = labels.join("");
  $("lanes").innerHTML = lanes.join("");
  S.tracks.forEach((track, i) => {
    const lane = $(`lane-${i}`);
    track.lane = lane;
    track.rows = Object.fromEntries(PARTS.map(([part]) => [part, lane.querySelector(part === "wave" ? "canvas.wave" : `.row.${part}`)]));
    track.labels = { words: document.querySelector(`.label.words[data-track="${i}"]`) };
  });
  $("content").style.height = `${RULER_H + S.tracks.length * laneHeight()}px`;
}

function selectTrack(i) {
  if (i === S.track) return;
  S.track = i;
  S.selection = new Set();
  S.primary = S.key = S.word = null;
  closeWordEditor();
  const track = cur();
  if (S.preview) {
    S.preview.load(`api/face.glb?track=${i}`).then(() => {
      S.preview.setWeights(track.state.channels, track.weights, track.state.frames);
      drawFace();
    }).catch((error) => { $("face-status").textContent = `no 3D preview: ${error.message || error}`; });
  }
  showTrack();
  render();
}

// ---------------------------------------------------------------- drawing
const x = (t) => t * S.pps;

function render() {
  if (!cur() || !cur().state) return;
  $("content").style.width = `${Math.ceil(x(lineEnd())) + 40}px`;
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
  S.tracks.forEach((track, i) => {
    if (!track.state) return;
    renderWords(track, i, near);
    renderPhonemes(track, near);
    renderMarkers(track, i, near);
    renderKeys(track, i, near);
  });
}

function onScroll() {
  const { left, width } = visibleRange();
  if (S.rendered && (left / S.pps < S.rendered.from || (left + width) / S.pps > S.rendered.to)) renderRows();
  drawCanvases();
}

// Rows are built as one HTML string each (long lines have thousands of blocks);
// dragging is handled by one listener per row kind (see bindControls).
function block(start, duration, html, classes, title, data = "") {
  return `<div class="block ${classes}"${data} title="${esc(title)}" style="left:${x(start)}px;width:${Math.max(2, x(duration) - 1)}px">${html}</div>`;
}

const esc = (s) => String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);

function renderWords(track, i, near) {
  const selected = (w) => (i === S.track && S.word === w.index ? " selected" : "");
  track.rows.words.innerHTML = track.state.words.filter((w) => near(w.start, w.end - w.start)).map((w) => block(
    w.start, w.end - w.start, esc(w.word), `word${selected(w)}`,
    `word ${w.index}: ${w.word} [${w.phonemes.join(" ")}] (double-click to retype, drag to move)`, ` data-index="${w.index}"`,
  )).join("");
}

function renderPhonemes(track, near) {
  // Phonemes merged into one marker have no times of their own: they share its span evenly.
  const html = [];
  for (const m of track.state.markers) {
    if (!m.active || m.phonemes.length === 0 || !near(m.start, m.duration)) continue;
    const share = m.duration / m.phonemes.length;
    m.phonemes.forEach((p, i) => html.push(block(m.start + i * share, share, esc(p), "phoneme", `${p} (${m.name})`)));
  }
  track.rows.phonemes.innerHTML = html.join("");
}

const klass = (state, viseme) => (state.visemes.find((v) => v.name === viseme) || { klass: "silence" }).klass;

function renderMarkers(track, i, near) {
  const state = track.state;
  track.rows.visemes.innerHTML = state.markers.filter((m) => near(m.start, m.duration)).map((m) => {
    const classes = ["marker", `klass-${klass(state, m.viseme)}`];
    if (!m.active) classes.push("deleted");
    if (m.reduction === "dropped") classes.push("dropped");
    if (m.edited) classes.push("edited");
    if (m.flagged) classes.push("flagged");
    if (i === S.track && S.selection.has(m.name)) classes.push("selected");
    const why = m.reduction === "dropped" ? `dropped: ${m.reason}` : m.reason;
    const title = `${m.name}: ${m.viseme} [${m.phonemes.join(" ")}] ${m.start.toFixed(3)} s + ${m.duration.toFixed(3)} s` +
      `${m.active ? "" : " (deleted)"}${why ? ` \u2014 ${why}` : ""}${m.edited ? " (edited)" : ""}` +
      `${m.flagged ? ` \u2014 flagged: the aligner is unsure of its start (confidence ${m.confidence.toFixed(2)})` : ""}`;
    const label = `<span class="vis">${esc(m.viseme)}</span><span class="ph">${esc(m.phonemes.join(" "))}</span>` +
      (m.reduction === "dropped" ? `<span class="why">${esc(m.reason)}</span>` : "");
    return block(m.start, m.duration, label, classes.join(" "), title, ` data-name="${esc(m.name)}"`);
  }).join("");
}

function renderKeys(track, i, near) {
  track.rows.expressions.innerHTML = track.state.expressions.filter((k) => near(k.start, k.duration)).map((k) => {
    const classes = ["key", k.expression, k.origin, i === S.track && S.key === k.name ? "selected" : ""].join(" ");
    return block(k.start, k.duration, esc(k.expression), classes, `${k.name}: ${k.expression} weight ${k.weight} (${k.origin})`, ` data-name="${esc(k.name)}"`);
  }).join("");
}

function visibleRange() {
  const scroller = $("scroller");
  return { left: scroller.scrollLeft, width: scroller.clientWidth };
}

// A canvas over the visible part of the timeline that stops at ``end`` seconds (the end of the line); null past it.
function prepareCanvas(canvas, left, width, end) {
  const drawn = Math.max(0, Math.min(width, Math.floor(x(end) - left)));
  canvas.hidden = drawn === 0;
  if (!drawn) return null;
  const ratio = window.devicePixelRatio || 1;
  canvas.style.left = `${left}px`;
  canvas.style.width = `${drawn}px`;
  canvas.width = Math.round(drawn * ratio);
  canvas.height = Math.round(canvas.clientHeight * ratio);
  const g = canvas.getContext("2d");
  g.setTransform(ratio, 0, 0, ratio, 0, 0);
  g.clearRect(0, 0, drawn, canvas.clientHeight);
  return { g, drawn };
}

function drawCanvases() {
  const { left, width } = visibleRange();
  const t0 = left / S.pps;
  const end = lineEnd();
  const t1 = Math.min(end, (left + width) / S.pps);
  // ruler: seconds on top, frames below, up to the end of the line
  const prepared = prepareCanvas($("ruler"), left, width, end);
  if (prepared) {
    const { g, drawn } = prepared;
    g.fillStyle = "#2f333a"; g.fillRect(0, 0, drawn, RULER_H);
    const steps = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 30, 60];
    const step = steps.find((s) => s * S.pps >= 60) || 60;
    g.fillStyle = "#c8ccd4"; g.strokeStyle = "#6b7280"; g.font = "10px system-ui"; g.lineWidth = 1;
    for (let t = Math.floor(t0 / step) * step; t <= t1; t += step) {
      const px = x(t) - left;
      g.beginPath(); g.moveTo(px + 0.5, 0); g.lineTo(px + 0.5, RULER_H); g.stroke();
      g.fillText(`${+t.toFixed(2)} s`, px + 3, 11);
    }
    const frameStep = [1, 2, 5, 10, 25, 50, 100, 250].find((n) => (n / fps()) * S.pps >= 40) || 500;
    g.fillStyle = "#8a8f98";
    for (let f = Math.floor((t0 * fps()) / frameStep) * frameStep; f / fps() <= t1; f += frameStep) {
      const px = x(f / fps()) - left;
      g.fillRect(px, 22, 1, 8);
      g.fillText(`${f}`, px + 2, 27);
    }
  }
  for (const track of S.tracks) if (track.state) drawWave(track, left, width);
}

// The track's waveform, up to the end of its line.
function drawWave(track, left, width) {
  const prepared = prepareCanvas(track.rows.wave, left, width, track.state.duration);
  if (!prepared) return;
  const { g: w, drawn } = prepared;
  w.fillStyle = "#20242a"; w.fillRect(0, 0, drawn, 60);
  const { rate, peaks } = track.state.waveform;
  w.fillStyle = "#5fa8d3";
  for (let px = 0; px < drawn; px++) {
    const a = Math.floor(((left + px) / S.pps) * rate);
    const b = Math.max(a + 1, Math.floor(((left + px + 1) / S.pps) * rate));
    let peak = 0;
    for (let i = a; i < b && i < peaks.length; i++) peak = Math.max(peak, peaks[i]);
    const h = (peak / 255) * 28;
    w.fillRect(px, 30 - h, 1, Math.max(1, 2 * h));
  }
}

function drawPlayhead() {
  if (!cur() || !cur().state) return;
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
const findMarker = (name) => st().markers.find((m) => m.name === name);
const findKey = (name) => st().expressions.find((k) => k.name === name);
const findWord = (index) => st().words.find((w) => w.index === index);
const shown = (m) => m.active && m.reduction !== "dropped" && m.duration > 0;

function fillSelect(select, names, labels = names) {
  const wanted = names.map(String).join("\u0000");
  if (select.dataset.filled === wanted) return;
  select.dataset.filled = wanted;
  select.replaceChildren(...names.map((n, i) => new Option(labels[i], n)));
}

function renderInspector() {
  const state = st();
  const names = state.visemes.map((v) => v.name);
  fillSelect($("viseme-select"), names);
  fillSelect($("insert-viseme"), names);
  fillSelect($("expression-select"), state.expressionNames);
  renderMarkerPanel(state);
  renderWordPanel(state);
  renderOptions(state);
  const flagged = state.markers.filter((m) => m.flagged).length;
  const spoken = state.markers.filter((m) => m.active && m.wordIndex >= 0).length;
  $("review-info").innerHTML = flagged
    ? `<span class="flag">${flagged}</span> of ${spoken} markers flagged: the aligner is unsure where they start. <kbd>N</kbd> jumps to the next.`
    : `No marker is flagged for review (${spoken} spoken markers).`;
  $("prev-flagged").disabled = $("next-flagged").disabled = flagged === 0;
}

function renderMarkerPanel(state) {
  const m = S.primary && findMarker(S.primary);
  const several = S.selection.size > 1;
  $("marker-controls").hidden = !m || several;
  if (several) {
    const listed = [...S.selection].slice(0, 12).join(", ");
    $("marker-info").innerHTML = `<b>${S.selection.size} markers selected</b>: ${esc(listed)}${S.selection.size > 12 ? ", \u2026" : ""}` +
      `<br><span class="reason">drag one to move them together; Ctrl+C copies them, Ctrl+V pastes at the playhead; Esc clears</span>`;
    return;
  }
  if (!m) {
    const k = S.key && findKey(S.key);
    $("marker-info").innerHTML = k ? `<b>${esc(k.name)}</b>: ${esc(k.expression)} ${k.start.toFixed(3)} s + ${k.duration.toFixed(3)} s, weight ${k.weight} (${k.origin}); Delete removes it`
      : "Click a block on the viseme row; shift-click or drag a box on the row to select several.";
    return;
  }
  const lang = state.language || { code: "en-us", rtl: false, phonesLang: "en-us" };
  const phones = `<bdi lang="${esc(lang.phonesLang)}" class="ipa">${esc(m.phonemes.join(" "))}</bdi>`;
  const word = `<bdi lang="${esc(lang.code)}" dir="${lang.rtl ? "rtl" : "auto"}" class="script">${esc(m.word)}</bdi>`;
  $("marker-info").innerHTML = `<b>${esc(m.name)}</b> ${esc(m.viseme)} [${phones}] word \u201c${word}\u201d<br>` +
    `${m.start.toFixed(3)} s + ${m.duration.toFixed(3)} s \u00b7 ${esc(m.reduction)}${m.active ? "" : " \u00b7 deleted"}${m.edited ? " \u00b7 edited" : ""}` +
    (m.flagged ? `<br><span class="flag">flagged</span>: the aligner is unsure of its start (confidence ${m.confidence.toFixed(2)})` : "") +
    (m.reason ? `<br><span class="reason">${esc(m.reason)}</span>` : "");
  $("viseme-select").value = m.viseme;
  $("intensity").value = m.intensity;
  $("intensity-value").textContent = m.intensity.toFixed(2);
  $("delete").disabled = !m.active;
  $("restore").disabled = m.active && m.reduction !== "dropped";
}

function renderWordPanel(state) {
  const w = S.word !== null && findWord(S.word);
  $("retype").hidden = !w;
  if (!w) {
    $("word-info").textContent = "Double-click a word to retype it or its phonemes; drag it to move it with its markers.";
    return;
  }
  const lang = state.language || { code: "en-us", rtl: false, phonesLang: "en-us" };
  $("word-info").innerHTML = `<b>word ${w.index}</b> \u201c<bdi lang="${esc(lang.code)}" class="script">${esc(w.word)}</bdi>\u201d ` +
    `[<bdi lang="${esc(lang.phonesLang)}" class="ipa">${esc(w.phonemes.join(" "))}</bdi>]<br>${w.start.toFixed(3)} \u2013 ${w.end.toFixed(3)} s` +
    `<br><span class="reason">double-click it (or Retype) to change its text or phonemes: that stretch is aligned again</span>`;
}

function renderOptions(state) {
  const { choices, options } = state;
  fillSelect($("opt-reduction"), choices.reduction, choices.reduction.map((n) => `${n}`));
  fillSelect($("opt-visemes"), choices.visemes);
  fillSelect($("opt-interpolation"), choices.interpolation);
  if (document.activeElement && document.activeElement.closest("#options-panel")) return;  // being changed
  $("opt-reduction").value = String(options.reduction);
  $("opt-visemes").value = options.visemes;
  $("opt-interpolation").value = options.interpolation;
  $("opt-modifier").value = options.modifier;
}

function applyOptions() {
  const { options } = st();
  const action = { type: "options" };
  const reduction = +$("opt-reduction").value;
  const modifier = +$("opt-modifier").value;
  if (reduction !== options.reduction) action.reduction = reduction;
  if ($("opt-visemes").value !== options.visemes) action.visemes = $("opt-visemes").value;
  if ($("opt-interpolation").value !== options.interpolation) action.interpolation = $("opt-interpolation").value;
  if (Math.abs(modifier - options.modifier) > 1e-9) action.modifier = modifier;
  if (Object.keys(action).length === 1) { say("the options are already these"); return; }
  const changed = Object.entries(action).filter(([k]) => k !== "type").map(([k, v]) => `${k} ${v}`).join(", ");
  edit(action, `options: ${changed}`);
}

// ---------------------------------------------------------------- selection
function select(names, primary = null) {
  S.selection = new Set(names);
  S.primary = primary ?? (names.length ? names[names.length - 1] : null);
  S.key = null;
  renderSelection();
}

function renderSelection() {
  const lane = cur().lane;
  for (const el of lane.querySelectorAll(".marker")) el.classList.toggle("selected", S.selection.has(el.dataset.name));
  for (const el of lane.querySelectorAll(".key")) el.classList.toggle("selected", el.dataset.name === S.key);
  for (const el of lane.querySelectorAll(".row.words .block")) el.classList.toggle("selected", +el.dataset.index === S.word);
  renderInspector();
}

function copySelection() {
  const markers = st().markers.filter((m) => S.selection.has(m.name) && shown(m)).sort((a, b) => a.start - b.start);
  if (!markers.length) { say("select markers to copy (click, shift-click or drag a box on the viseme row)"); return; }
  const first = markers[0].start;
  S.clipboard = markers.map((m) => ({ viseme: m.viseme, offset: Math.round((m.start - first) * 1e6) / 1e6, duration: m.duration, intensity: m.intensity }));
  say(`copied ${markers.length} marker${markers.length === 1 ? "" : "s"}; Ctrl+V pastes them at the playhead`);
}

function paste() {
  if (!S.clipboard.length) { say("nothing copied yet: select markers and press Ctrl+C"); return; }
  edit({ type: "paste", start: snapped(S.time), markers: S.clipboard, trim: $("trim").checked },
    `paste ${S.clipboard.length} marker${S.clipboard.length === 1 ? "" : "s"}`);
}

function jumpFlagged(forward) {
  const flagged = st().markers.filter((m) => m.flagged).sort((a, b) => a.start - b.start);
  if (!flagged.length) { say("no marker of this track is flagged for review"); return; }
  const next = forward ? flagged.find((m) => m.start > S.time + 1e-6) : [...flagged].reverse().find((m) => m.start < S.time - 1e-6);
  if (!next) { say(forward ? "no flagged marker after the playhead" : "no flagged marker before the playhead"); return; }
  S.playing = false;
  for (const track of S.tracks) track.audio.pause();
  seek(next.start);
  followPlayhead();
  select([next.name]);
  renderRows();
  drawCanvases();
  drawFace();
  say(`flagged: ${next.name} ${next.viseme} at ${next.start.toFixed(3)} s (confidence ${next.confidence.toFixed(2)})`);
}

// ---------------------------------------------------------------- the word editor
function openWordEditor(index) {
  closeWordEditor();
  const w = findWord(index);
  if (!w) return;
  S.word = index;
  renderSelection();
  const lang = st().language || { code: "en-us", rtl: false, phonesLang: "en-us" };
  const form = document.createElement("div");
  form.id = "word-editor";
  form.innerHTML = `<input id="word-text" lang="${esc(lang.code)}" dir="${lang.rtl ? "rtl" : "ltr"}" value="${esc(w.word)}" title="the word's text">` +
    `<input id="word-phonemes" lang="${esc(lang.phonesLang)}" value="${esc(w.phonemes.join(" "))}" title="its phonemes, separated by spaces">` +
    `<span class="hint">Enter saves \u00b7 Esc cancels</span>`;
  const row = cur().rows.words;
  form.style.left = `${Math.max(0, x(w.start))}px`;
  form.style.top = `${row.offsetTop + row.offsetHeight}px`;
  cur().lane.appendChild(form);
  form.addEventListener("keydown", (event) => {
    event.stopPropagation();
    if (event.key === "Escape") { event.preventDefault(); closeWordEditor(); say("word left as it was"); }
    else if (event.key === "Enter") { event.preventDefault(); saveWord(w); }
  });
  form.addEventListener("mousedown", (event) => event.stopPropagation());
  const text = $("word-text");
  text.focus();
  text.select();
}

function closeWordEditor() {
  const form = $("word-editor");
  if (form) form.remove();
}

async function saveWord(w) {
  const text = $("word-text").value.trim();
  const phonemes = $("word-phonemes").value.trim().split(/\s+/).filter(Boolean).join(" ");
  const action = { type: "retypeWord", word: w.index };
  if (text && text !== w.word) action.text = text;
  if (phonemes && phonemes !== w.phonemes.join(" ")) action.phonemes = phonemes;
  if (!action.text && !action.phonemes) { closeWordEditor(); say("word left as it was"); return; }
  const what = action.text ? `\u201c${action.text}\u201d` : `[${action.phonemes}]`;
  if (await edit(action, `retype word ${w.index} as ${what}`) === 200) closeWordEditor();
}

// ---------------------------------------------------------------- dragging
function blurActive() {
  if (document.activeElement && document.activeElement !== document.body) document.activeElement.blur();
}

function contentX(event) {
  const scroller = $("scroller");
  return event.clientX - scroller.getBoundingClientRect().left + scroller.scrollLeft;
}

function onVisemesDown(event, i) {
  if (event.button !== 0) return;
  selectTrack(i);
  const el = event.target.closest(".marker");
  const item = el && findMarker(el.dataset.name);
  event.preventDefault();
  blurActive();
  if (!item) { beginBand(event, i); return; }
  if (event.shiftKey) {  // add to or take from the selection
    const names = new Set(S.selection);
    if (names.has(item.name)) names.delete(item.name); else names.add(item.name);
    select([...names], names.has(item.name) ? item.name : [...names].pop() ?? null);
    return;
  }
  const offset = event.clientX - el.getBoundingClientRect().left;
  const width = el.getBoundingClientRect().width;
  const mode = offset <= EDGE_PX ? "start" : offset >= width - EDGE_PX ? "end" : "move";
  const group = mode === "move" && S.selection.has(item.name) && S.selection.size > 1;
  if (group) { S.primary = item.name; renderSelection(); }
  else select([item.name]);
  const els = group ? [...cur().rows.visemes.querySelectorAll(".marker.selected")].map((e) => ({ e, left: parseFloat(e.style.left) })) : [];
  S.drag = { el, item, kind: group ? "group" : "marker", mode, x0: event.clientX, moved: false, track: i, els };
}

function onKeysDown(event, i) {
  if (event.button !== 0) return;
  const el = event.target.closest(".key");
  if (!el) return;
  selectTrack(i);
  const item = findKey(el.dataset.name);
  event.preventDefault();
  blurActive();
  S.selection = new Set();
  S.primary = null;
  S.key = item.name;
  renderSelection();
  const offset = event.clientX - el.getBoundingClientRect().left;
  const width = el.getBoundingClientRect().width;
  const mode = offset <= EDGE_PX ? "start" : offset >= width - EDGE_PX ? "end" : "move";
  S.drag = { el, item, kind: "key", mode, x0: event.clientX, moved: false, track: i, els: [] };
}

function onWordsDown(event, i) {
  if (event.button !== 0) return;
  const el = event.target.closest(".block");
  if (!el) return;
  selectTrack(i);
  const item = findWord(+el.dataset.index);
  event.preventDefault();
  blurActive();
  S.word = item.index;
  renderSelection();
  S.drag = { el, item, kind: "word", mode: "move", x0: event.clientX, moved: false, track: i, els: [] };
}

function beginBand(event, i) {
  const band = document.createElement("div");
  band.id = "band";
  cur().rows.visemes.appendChild(band);
  S.band = { track: i, x0: contentX(event), x1: contentX(event), el: band, additive: event.shiftKey };
  drawBand();
}

function drawBand() {
  const b = S.band;
  b.el.style.left = `${Math.min(b.x0, b.x1)}px`;
  b.el.style.width = `${Math.abs(b.x1 - b.x0)}px`;
}

function endBand() {
  const b = S.band;
  S.band = null;
  b.el.remove();
  const t0 = Math.min(b.x0, b.x1) / S.pps, t1 = Math.max(b.x0, b.x1) / S.pps;
  if (Math.abs(b.x1 - b.x0) < 3) { if (!b.additive) select([]); return; }  // a click on the empty row clears the selection
  const inside = st().markers.filter((m) => m.active && m.start < t1 && m.start + m.duration > t0).map((m) => m.name);
  select(b.additive ? [...new Set([...S.selection, ...inside])] : inside);
  say(`${S.selection.size} marker${S.selection.size === 1 ? "" : "s"} selected`);
}

function dragTimes(d, event) {
  const dt = (event.clientX - d.x0) / S.pps;
  const start = d.item.start, end = d.item.start + d.item.duration;
  if (d.mode === "move") return { start: Math.max(0, snapped(start + dt)), duration: d.item.duration };
  if (d.mode === "start") { const s = Math.min(end - SHORTEST, Math.max(0, snapped(start + dt))); return { start: s, duration: end - s }; }
  return { start, duration: Math.max(SHORTEST, snapped(end + dt) - start) };
}

// The shift that puts the dragged item's start where the pointer took it (on a frame with snapping).
function dragShift(d, event) {
  const start = d.item.start;
  const moved = Math.max(0, snapped(start + (event.clientX - d.x0) / S.pps));
  return Math.round((moved - start) * 1e9) / 1e9;
}

window.addEventListener("mousemove", (event) => {
  if (S.scrubbing) { seekFromCanvas(event); grain(S.time); return; }
  if (S.band) { S.band.x1 = contentX(event); drawBand(); return; }
  const d = S.drag;
  if (!d) return;
  if (Math.abs(event.clientX - d.x0) > 2) d.moved = true;
  if (!d.moved) return;
  if (d.kind === "group" || d.kind === "word") {
    const px = x(dragShift(d, event));
    if (d.kind === "word") d.el.style.transform = `translateX(${px}px)`;
    for (const { e, left } of d.els) e.style.left = `${left + px}px`;
    return;
  }
  const { start, duration } = dragTimes(d, event);
  d.el.style.left = `${x(start)}px`;
  d.el.style.width = `${Math.max(2, x(duration) - 1)}px`;
});

window.addEventListener("mouseup", (event) => {
  S.scrubbing = false;
  if (S.band) { endBand(); return; }
  const d = S.drag;
  if (!d) return;
  S.drag = null;
  if (!d.moved) return;
  const trim = $("trim").checked;
  if (d.kind === "group" || d.kind === "word") {
    const shift = dragShift(d, event);
    if (shift === 0) { render(); return; }
    if (d.kind === "group") edit({ type: "moveMarkers", markers: [...S.selection], shift, trim }, `move ${S.selection.size} markers`, d.track);
    else edit({ type: "moveWord", word: d.item.index, shift, trim }, `move word ${d.item.index} \u201c${d.item.word}\u201d`, d.track);
    return;
  }
  const { start, duration } = dragTimes(d, event);
  const action = d.kind === "marker" ? { type: "retime", marker: d.item.name, trim } : { type: "moveExpression", key: d.item.name };
  if (d.mode !== "end") action.start = start;
  if (d.mode !== "move") action.duration = duration;
  edit(action, `${d.mode === "move" ? "move" : "retime"} ${d.item.name}`, d.track);
});

// ---------------------------------------------------------------- controls
function seekFromCanvas(event) {
  seek(contentX(event) / S.pps);
  drawFace();
}

function zoom(factor) {
  const scroller = $("scroller");
  const centre = (scroller.scrollLeft + scroller.clientWidth / 2) / S.pps;
  S.pps = Math.min(4000, Math.max(20, S.pps * factor));
  closeWordEditor();
  render();
  scroller.scrollLeft = Math.max(0, centre * S.pps - scroller.clientWidth / 2);
  renderRows();
  drawCanvases();
}

function deleteSelected() {
  if (S.selection.size > 1) { say("select one marker to delete it"); return; }
  const m = S.primary && findMarker(S.primary);
  if (m && m.active) edit({ type: "delete", marker: m.name }, `delete ${m.name}`);
  const k = !m && S.key && findKey(S.key);
  if (k) edit({ type: "deleteExpression", key: k.name }, `delete ${k.name}`);
}

async function download(format) {
  const response = await fetch(`api/export?format=${encodeURIComponent(format)}&track=${S.track}`);
  if (!response.ok) {
    const text = await response.text();
    let error = text;
    try { error = JSON.parse(text).error; } catch (_) { /* not JSON: the text itself */ }
    say(error || `the export was refused (${response.status})`, true);
    return;
  }
  const disposition = response.headers.get("Content-Disposition") || "";
  const exact = /filename\*=UTF-8''([^;]+)/.exec(disposition), plain = /filename="([^"]+)"/.exec(disposition);
  const link = document.createElement("a");
  link.href = URL.createObjectURL(await response.blob());
  link.download = exact ? decodeURIComponent(exact[1]) : plain ? plain[1] : format;
  document.body.appendChild(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(link.href), 60_000);
  say(`exported ${link.download}`);
}

function bindControls() {
  $("play").onclick = togglePlay;
  $("zoom-in").onclick = () => zoom(1.5);
  $("zoom-out").onclick = () => zoom(1 / 1.5);
  $("undo").onclick = () => send("undo", {}, "undo");
  $("redo").onclick = () => send("redo", {}, "redo");
  $("reload").onclick = reload;
  $("message").onclick = () => { if (S.message) $("message").classList.toggle("open"); };
  // click to seek; hold and drag to scrub (the face follows the playhead, a grain of the dialogue sounds)
  const scrub = (event) => {
    if (event.button !== 0) return;
    event.preventDefault();
    S.scrubbing = true;
    if (S.audioContext && S.audioContext.state === "suspended") S.audioContext.resume();
    seekFromCanvas(event);
    grain(S.time);
  };
  $("ruler").addEventListener("mousedown", scrub);
  $("scroller").addEventListener("scroll", onScroll);
  $("scroller").addEventListener("wheel", (event) => {
    if (event.ctrlKey) { event.preventDefault(); zoom(event.deltaY < 0 ? 1.25 : 0.8); }
  }, { passive: false });
  $("labels").addEventListener("click", (event) => {
    const label = event.target.closest(".label[data-track]");
    if (label) selectTrack(+label.dataset.track);
  });
  $("lanes").addEventListener("mousedown", (event) => {
    const lane = event.target.closest(".lane");
    if (!lane) return;
    const i = +lane.dataset.track;
    if (event.target.closest("canvas.wave")) { selectTrack(i); scrub(event); }
    else if (event.target.closest(".row.visemes")) onVisemesDown(event, i);
    else if (event.target.closest(".row.expressions")) onKeysDown(event, i);
    else if (event.target.closest(".row.words")) onWordsDown(event, i);
    else if (event.target.closest(".lane-title")) selectTrack(i);
  });
  $("lanes").addEventListener("dblclick", (event) => {
    const el = event.target.closest(".row.words .block");
    if (el) { event.preventDefault(); openWordEditor(+el.dataset.index); }
  });
  $("retype").onclick = () => { if (S.word !== null) openWordEditor(S.word); };
  $("delete").onclick = deleteSelected;
  $("restore").onclick = () => edit({ type: "restore", marker: S.primary }, `restore ${S.primary}`);
  // A menu, slider or checkbox gives the keyboard back once used: otherwise the arrows
  // would change the viseme again instead of stepping a frame, and space would flip "trim".
  $("viseme-select").onchange = (e) => { e.target.blur(); edit({ type: "replace", marker: S.primary, viseme: e.target.value }, `replace ${S.primary}`); };
  $("intensity").oninput = (e) => { $("intensity-value").textContent = (+e.target.value).toFixed(2); };
  $("intensity").onchange = (e) => { e.target.blur(); edit({ type: "intensity", marker: S.primary, value: +e.target.value }, `intensity of ${S.primary}`); };
  $("trim").onchange = (e) => e.target.blur();
  $("snap").onchange = (e) => e.target.blur();
  $("export").onchange = (e) => { const format = e.target.value; e.target.value = ""; e.target.blur(); if (format) download(format); };
  for (const id of ["opt-reduction", "opt-visemes", "opt-interpolation"]) $(id).addEventListener("change", (e) => e.target.blur());
  $("apply-options").onclick = applyOptions;
  $("next-flagged").onclick = () => jumpFlagged(true);
  $("prev-flagged").onclick = () => jumpFlagged(false);
  for (const button of document.querySelectorAll("button")) button.addEventListener("click", () => button.blur());
  // The inserted marker fits the room at the playhead: shorter than asked when the next marker is near.
  $("insert").onclick = () => edit({
    type: "insert", viseme: $("insert-viseme").value, start: snapped(S.time),
    duration: +$("insert-duration").value, trim: $("trim").checked, fit: true,
  }, `insert ${$("insert-viseme").value}`);
  $("add-expression").onclick = () => edit({
    type: "expression", expression: $("expression-select").value, start: Math.round(S.time * 1000) / 1000,
    duration: +$("expression-duration").value,
  }, `add ${$("expression-select").value}`);
  for (const button of document.querySelectorAll("[data-camera]")) button.onclick = () => S.preview && S.preview.camera(button.dataset.camera);
  window.addEventListener("keydown", (event) => {
    if (event.target.closest("input, select")) return;
    const mod = event.ctrlKey || event.metaKey;
    const key = event.key.toLowerCase();
    if (event.code === "Space") { event.preventDefault(); togglePlay(); }
    else if (event.key === "ArrowRight" || event.key === "ArrowLeft") {
      event.preventDefault();
      S.playing = false;
      for (const track of S.tracks) track.audio.pause();
      seek((frameOf(S.time) + (event.key === "ArrowRight" ? 1 : -1)) / fps());
    } else if (event.key === "Delete" || event.key === "Backspace") { event.preventDefault(); deleteSelected(); }
    else if (event.key === "Escape") { select([]); S.word = null; renderSelection(); }
    else if (mod && key === "z") { event.preventDefault(); send(event.shiftKey ? "redo" : "undo", {}, event.shiftKey ? "redo" : "undo"); }
    else if (mod && key === "y") { event.preventDefault(); send("redo", {}, "redo"); }
    else if (mod && key === "c") { event.preventDefault(); copySelection(); }
    else if (mod && key === "v") { event.preventDefault(); paste(); }
    else if (!mod && key === "n") { event.preventDefault(); jumpFlagged(!event.shiftKey); }
  });
}

// Each track's dialogue: an audio element to play, and decoded samples for the scrubbing grains.
async function loadAudio(track, i) {
  const response = await fetch(`api/audio?track=${i}`, { cache: "no-store" });
  if (!response.ok) { say(`${track.name} has no audio file`); return; }
  const blob = await response.blob();
  if (track.audio.src) URL.revokeObjectURL(track.audio.src);
  track.audio.src = URL.createObjectURL(blob);
  track.audio.preload = "auto";
  track.audioReady = true;
  try {
    track.buffer = await S.audioContext.decodeAudioData(await blob.arrayBuffer());
  } catch (error) {
    track.buffer = null;  // scrubbing stays silent; playback still works
  }
}

// The track's dialogue changed (a TTS word spoken again, or its undo): its waveform and its sound again.
async function newAudio(track, i) {
  const { status, data } = await api(`state?track=${i}`);
  if (status === 200 && data.version === track.state.version) track.state.waveform = data.waveform;
  await loadAudio(track, i);
  drawCanvases();
}

async function loadFace() {
  try {
    S.preview = new Preview($("face"));
    await S.preview.load(`api/face.glb?track=${S.track}`);
    S.preview.setWeights(st().channels, cur().weights, st().frames);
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
  S.tracks = data.tracks.map((name) => ({ name, state: null, weights: null, audio: new Audio(), audioReady: false, buffer: null }));
  buildLanes();
  adopt(data);
  for (let i = 1; i < S.tracks.length; i++) {
    const other = await api(`state?track=${i}`);
    if (other.status !== 200) { say(other.data.error, true); return; }
    adopt(other.data);
  }
  const names = S.tracks.map((t) => t.name).join(" + ");
  $("shot-name").textContent = names;
  $("shot-name").title = names;
  document.title = `${names} \u2014 usdface studio`;
  fillSelect($("export"), ["", ...data.exportFormats.map((f) => f.name)], ["Export\u2026", ...data.exportFormats.map((f) => `${f.title} (${f.suffix})`)]);
  const notes = [];
  S.tracks.forEach((track) => {
    const state = track.state;
    if (state.animationLayers && state.animationLayers.length) {
      notes.push(`${track.name}: the face plays ${state.animationLayers.join(", ")} (sublayered in edits.usda over the bake): track edits are saved but do not show until that layer is removed`);
    }
    if (state.orphans && state.orphans.length) {
      notes.push(`${track.name}: ${state.orphans.length} edit(s) in edits.usda name markers the track no longer has (kept, not shown): ${state.orphans.map((p) => p.split("/").pop()).join(", ")}`);
    }
  });
  if (notes.length) say(notes.join("; "));
  S.audioContext = new AudioContext();
  await Promise.all([...S.tracks.map((track, i) => loadAudio(track, i)), loadFace()]);
  requestAnimationFrame(tick);
  window.usdfaceStudio.ready = true;
}

// What the page exposes for scripting and tests: the selected track's state, every track's, the clock and the last edit.
window.usdfaceStudio = {
  ready: false,
  get state() { return st(); },
  get tracks() { return S.tracks.map((t) => t.state); },
  get track() { return S.track; },
  get time() { return S.time; },
  get frame() { return cur() && cur().state ? frameOf(S.time) : 0; },
  get lastEdit() { return S.lastEdit; },
  get message() { return S.message; },
  get preview() { return S.preview; },
  get pixelsPerSecond() { return S.pps; },
  get selection() { return [...S.selection]; },
  get clipboard() { return S.clipboard; },
  get grains() { return S.grains; },
  get lastGrain() { return S.lastGrain; },
  get scrubbable() { return S.tracks.map((t) => !!t.buffer); },
  seekFrame(frame) { seek(frame / fps()); drawFace(); },
  seek(time) { seek(time); drawFace(); },
  selectTrack,
  play: togglePlay,
  get playing() { return S.playing; },
};

main();
