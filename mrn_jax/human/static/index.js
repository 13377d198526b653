// The labelling page: shows the next ready pair, sends the person's label,
// polls the trainer's state. Plain JS, no build step.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
const POLL_MS = 1000;
const KEYS = {
  ArrowLeft: "left", a: "left", A: "left",
  ArrowRight: "right", d: "right", D: "right",
  ArrowUp: "equal", e: "equal", E: "equal", "=": "equal",
  s: "skip", S: "skip", " ": "skip",
};

const el = (id) => document.getElementById(id);
const videos = [el("video0"), el("video1")];
let current = null;   // {session, pair, videos} on screen, or null
let sending = false;  // a label request is in flight
let curveVersion = null;

function withToken(path) {
  return path + (path.includes("?") ? "&" : "?") + "token=" +
    encodeURIComponent(TOKEN);
}

async function api(path, body) {
  const options = {headers: {"X-Label-Token": TOKEN}, cache: "no-store"};
  if (body !== undefined) {
    options.method = "POST";
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body);
  }
  const response = await fetch(path, options);
  let payload = {};
  try { payload = await response.json(); } catch (e) { /* not JSON */ }
  return {status: response.status, payload};
}

function showError(message) {
  el("error").textContent = message || "";
  el("error").hidden = !message;
}

function showText(id, value) {
  el(id).textContent = value === null || value === undefined ? "—" : value;
}

function percent(x) {
  return typeof x === "number" ? (100 * x).toFixed(1) + " %" : x;
}

function showExtraInfo(info) {
  const box = el("extra");
  box.replaceChildren();
  for (const [key, value] of Object.entries(info || {})) {
    if (key === "labels_left" || key === "accuracy") continue;
    const row = document.createElement("div");
    const dt = document.createElement("dt");
    const dd = document.createElement("dd");
    dt.textContent = key.replaceAll("_", " ");
    dd.textContent = typeof value === "object" ? JSON.stringify(value) : value;
    row.append(dt, dd);
    box.append(row);
  }
}

function showCurve(version) {
  if (version === null || version === undefined || version === curveVersion)
    return;
  curveVersion = version;
  el("curve").src = withToken("/curve.png?v=" + version);
  el("curve-box").hidden = false;
}

function showState(state) {
  showText("session", state.session);
  showText("labels-left", state.labels_left);
  showText("accuracy", percent(state.accuracy));
  showText("remaining", state.session === null ? null :
    state.pairs_remaining + " of " + state.num_pairs);
  showExtraInfo(state.info);
  showCurve(state.curve);
  if (state.failure) {  // the run stopped: say why, ask nothing more
    if (current) clearPair();
    el("status").textContent = "The run stopped.";
    showError("The run stopped: " + state.failure);
    return;
  }
  if (current && state.session !== current.session) clearPair();
  if (current) return;
  el("status").textContent = state.status === "idle" && state.session !== null
    ? "Session " + state.session + " is labelled: waiting for the trainer…"
    : "Waiting for the trainer…";
}

// Both videos restart together whenever both have ended, so the shorter
// waits on its last frame for the longer and they never drift apart.
function restartTogether() {
  for (const v of videos) {
    v.pause();
    v.currentTime = 0;
  }
  for (const v of videos) v.play().catch(() => {});
}

function onEnded() {
  if (videos.every((v) => v.ended || v.error)) restartTogether();
}

function showPair(pair) {
  current = pair;
  el("pair").dataset.session = pair.session;
  el("pair").dataset.pair = pair.pair;
  el("status").textContent = "Session " + pair.session + " · pair " +
    pair.pair;
  let loading = videos.length;
  videos.forEach((v, side) => {
    v.pause();
    v.oncanplay = () => {
      v.oncanplay = null;
      if (--loading === 0) restartTogether();
    };
    v.src = withToken(pair.videos[side]);
    v.load();
  });
  el("pair").hidden = false;
  enableButtons(true);
}

function enableButtons(on) {
  for (const b of document.querySelectorAll("#buttons button")) {
    b.disabled = !on;
  }
}

function clearPair() {
  current = null;
  el("pair").hidden = true;
  delete el("pair").dataset.pair;
  enableButtons(false);
  for (const v of videos) {
    v.pause();
    v.removeAttribute("src");
    v.load();
  }
}

async function fetchNext() {
  if (current || sending) return;
  const {status, payload} = await api("/api/next");
  if (status !== 200) return showError(payload.error || "HTTP " + status);
  showState(payload.state);
  if (payload.pair && !current) showPair(payload.pair);
}

async function sendLabel(label) {
  if (!current || sending) return;
  sending = true;
  const pair = current;
  try {
    const {status, payload} = await api("/api/label",
      {session: pair.session, pair: pair.pair, label});
    if (status === 200 || status === 409) {
      // 409: labelled already (another tab); just move on.
      showError(null);
      clearPair();
    } else {
      showError(payload.error || "HTTP " + status);
      if (status === 400 || status === 404) clearPair();
    }
  } catch (e) {
    showError("The trainer is not answering: " + e);
  } finally {
    sending = false;
  }
  await fetchNext();
}

async function poll() {
  try {
    if (current) {
      const {status, payload} = await api("/api/state");
      if (status === 200) showState(payload);
      else showError(payload.error || "HTTP " + status);
    } else {
      await fetchNext();
    }
    if (el("error").textContent.startsWith("The trainer")) showError(null);
  } catch (e) {
    showError("The trainer is not answering: " + e);
  }
  setTimeout(poll, POLL_MS);
}

function onKey(event) {
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  const label = KEYS[event.key];
  if (!label) return;
  event.preventDefault();  // no scrolling, no click on a focused button
  if (!event.repeat) sendLabel(label);
}

function init() {
  for (const v of videos) {
    v.addEventListener("ended", onEnded);
    v.addEventListener("error", () => {
      if (current && v.getAttribute("src")) {
        showError("A video of this pair cannot be played.");
      }
    });
  }
  enableButtons(false);
  for (const button of document.querySelectorAll("#buttons button")) {
    button.addEventListener("click", () => {
      button.blur();
      sendLabel(button.dataset.label);
    });
  }
  document.addEventListener("keydown", onKey);
  document.addEventListener("keyup", (e) => {
    if (e.key === " ") e.preventDefault();
  });
  poll();
}

init();
