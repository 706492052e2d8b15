// dac-ros web teleop: the keyboard, a mouse drag and a gamepad -> velocity + clutch events over a
// websocket; the node integrates them into the recorder's controller pose (dac_ros/web_teleop.py).
// The server's "hello" message carries every setting (key map, speeds, mappings): none is defined here.
"use strict";

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get("token");

// What tests and benchmarks read: frames shown, the last status, and the input changes sent.
const teleop = window.webTeleop = { connected: false, config: null, frames: 0, status: null, sent: 0,
                                    events: [], notes: [] };

let ws = null;
let config = null;
let speed = 0;                  // keyboard speed, m/s (w / x change it)
let keyClutch = false;          // toggled by space and the Clutch button
const held = new Set();         // motion keys held down
let drag = null;                // {x0, y0, dx, dy, z}: the mouse drag in progress
let pad = { velocity: [0, 0, 0], deadman: false, buttons: null, name: "" };
let lastSent = "";

function now() { return performance.timeOrigin + performance.now(); }

function connect() {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  ws = new WebSocket(`${scheme}//${location.host}/ws` + (token ? `?token=${encodeURIComponent(token)}` : ""));
  ws.binaryType = "blob";
  ws.onopen = () => { teleop.connected = true; showConnection("connected", true); };
  ws.onclose = () => {
    teleop.connected = false;
    showConnection("disconnected: retrying…", false);
    setTimeout(connect, 1000);
  };
  ws.onmessage = (message) => {
    if (message.data instanceof Blob) { showFrame(message.data); return; }
    const data = JSON.parse(message.data);
    if (data.type === "hello") { configure(data.config); }
    else if (data.type === "status") { showStatus(data); }
    else if (data.type === "rejected") { note(`event refused: ${data.text}`); }
  };
}

let beat = null;
function configure(received) {
  config = teleop.config = received;
  if (!speed) { speed = config.keys.speed; }
  lastSent = "";
  clearInterval(beat);
  beat = setInterval(heartbeat, config.send_period_ms);
  send(null);
}

// ------------------------------------------------------------------ the velocity

function norm(v) { return Math.hypot(v[0], v[1], v[2]); }
function add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; }
function scaled(v, s) { return [v[0] * s, v[1] * s, v[2] * s]; }

function keyVelocity() {
  let sum = [0, 0, 0];
  for (const key of held) { sum = add(sum, config.keys.directions[key]); }
  const n = norm(sum);
  return n > 0 ? scaled(sum, speed / n) : sum;
}

function dragVelocity() {
  if (!drag) { return [0, 0, 0]; }
  const r = Math.hypot(drag.dx, drag.dy);
  if (r === 0) { return [0, 0, 0]; }
  const k = config.mouse.speed * Math.min(r, config.mouse.radius) / config.mouse.radius / r;
  // Screen up (negative dy) is +x, or +z with Shift; screen left (negative dx) is +y.
  return drag.z ? [0, -drag.dx * k, -drag.dy * k] : [-drag.dy * k, -drag.dx * k, 0];
}

function state() {
  let v = add(add(keyVelocity(), dragVelocity()), pad.velocity);
  const n = norm(v);
  if (n > config.max_speed) { v = scaled(v, config.max_speed / n); }
  return { type: "input", velocity: v, clutch: keyClutch || drag !== null || pad.deadman };
}

// Sends the input state. ``cause``: the browser event that may have changed it, or null. A change is
// logged with the event's time (teleop.events: what the latency benchmark reads).
function send(cause) {
  if (!config || !ws || ws.readyState !== WebSocket.OPEN) { return; }
  const current = state();
  const text = JSON.stringify(current);
  if (text !== lastSent) {
    const t = cause && cause.timeStamp !== undefined ? performance.timeOrigin + cause.timeStamp : now();
    teleop.events.push({ t: t, sent: now(), velocity: current.velocity, clutch: current.clutch });
    if (teleop.events.length > 5000) { teleop.events.splice(0, 1000); }
  }
  lastSent = text;
  ws.send(text);
  teleop.sent += 1;
  showInputs();
}

function episode(action) {
  if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify({ type: "episode", action: action })); }
}

// ------------------------------------------------------------------ keyboard

function keyName(event) { return event.key.length === 1 ? event.key.toLowerCase() : event.key; }

document.addEventListener("keydown", (event) => {
  if (!config || event.ctrlKey || event.altKey || event.metaKey) { return; }
  const key = keyName(event);
  if (key in config.keys.directions) {
    event.preventDefault();
    if (!held.has(key)) { held.add(key); send(event); }
    return;
  }
  const command = config.keys.commands[key];
  if (command === undefined) { return; }
  event.preventDefault();
  if (event.repeat) { return; }
  if (command === "clutch") { keyClutch = !keyClutch; }
  else if (command === "halt") { held.clear(); }
  else if (command === "faster") { speed = Math.min(speed * config.keys.speed_factor, config.max_speed); }
  else if (command === "slower") { speed = speed / config.keys.speed_factor; }
  else { episode(command); }
  send(event);
});

document.addEventListener("keyup", (event) => {
  const key = keyName(event);
  if (held.delete(key)) { send(event); }
});

window.addEventListener("blur", () => { held.clear(); drag = null; $("pad").classList.remove("dragging"); send(null); });

// ------------------------------------------------------------------ mouse drag (the button is the clutch)

const padArea = $("pad");
padArea.addEventListener("pointerdown", (event) => {
  if (event.button !== 0) { return; }
  padArea.setPointerCapture(event.pointerId);
  drag = { x0: event.clientX, y0: event.clientY, dx: 0, dy: 0, z: event.shiftKey };
  padArea.classList.add("dragging");
  send(event);
});
padArea.addEventListener("pointermove", (event) => {
  if (!drag) { return; }
  drag.dx = event.clientX - drag.x0;
  drag.dy = event.clientY - drag.y0;
  drag.z = event.shiftKey;
  send(event);
});
function endDrag(event) {
  if (!drag) { return; }
  drag = null;
  padArea.classList.remove("dragging");
  send(event);
}
padArea.addEventListener("pointerup", endDrag);
padArea.addEventListener("pointercancel", endDrag);
padArea.addEventListener("lostpointercapture", endDrag);

// ------------------------------------------------------------------ gamepad (polled)

function pollGamepad() {
  const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()).filter((p) => p && p.connected) : [];
  if (pads.length === 0) {
    pad = { velocity: [0, 0, 0], deadman: false, buttons: null, name: "" };
    return;
  }
  const gp = pads[0], c = config.gamepad;
  const v = [0, 0, 0];
  for (let i = 0; i < 3; i++) {
    const a = c.axes[i] >= 0 && c.axes[i] < gp.axes.length ? gp.axes[c.axes[i]] : 0;
    v[i] = Math.abs(a) < c.deadband ? 0 : c.scale[i] * a;
  }
  const pressed = (i) => i >= 0 && i < gp.buttons.length && gp.buttons[i].pressed;
  const buttons = {};
  for (const [action, index] of Object.entries(c.buttons)) {
    buttons[action] = pressed(index);
    if (pad.buttons && buttons[action] && !pad.buttons[action]) { episode(action); }  // a press, not a hold
  }
  pad = { velocity: v, deadman: c.deadman_button < 0 || pressed(c.deadman_button), buttons: buttons, name: gp.id };
}

// ------------------------------------------------------------------ the page

$("start").addEventListener("click", () => episode("start"));
$("stop").addEventListener("click", () => episode("stop"));
$("discard").addEventListener("click", () => episode("discard"));
$("clutch").addEventListener("click", (event) => { keyClutch = !keyClutch; send(event); });
for (const id of ["start", "stop", "discard", "clutch"]) {
  $(id).addEventListener("keydown", (event) => { if (event.key === " ") { event.preventDefault(); } });
}

let frameUrl = null;
function showFrame(blob) {
  const url = URL.createObjectURL(blob);
  const image = $("camera");
  image.onload = () => {
    if (frameUrl) { URL.revokeObjectURL(frameUrl); }
    frameUrl = url;
    teleop.frames += 1;
    $("no-camera").style.display = "none";
  };
  image.src = url;
}

function showConnection(text, good) {
  const element = $("connection");
  element.textContent = text;
  element.className = good ? "good" : "bad";
}

function showStatus(s) {
  teleop.status = s;
  $("goal").textContent = s.goal ? `${s.goal} (episode ${s.goal_episode}, ${s.task})` : "no episode goal yet";
  $("recorder").textContent = s.recorder;
  $("episode").textContent = s.episode === null ? "no step yet" : `${s.episode}, step ${s.step}`;
  $("ended").textContent = `${s.ended} (${s.successes} successful)`;
  $("last-result").textContent = s.last_result || "–";
  $("message").textContent = s.message || "–";
  const rejected = Object.values(s.rejected).reduce((a, b) => a + b, 0);
  if (!s.driving) { $("notice").textContent = "another page drives the arm: reload this one to take over"; }
  else if (rejected) { $("notice").textContent = `${rejected} events refused; last: ${s.last_rejection}`; }
  else { $("notice").textContent = ""; }
}

function note(text) { teleop.notes.push(text); $("notice").textContent = text; }

function showInputs() {
  if (!config) { return; }
  const s = state();
  const clutch = $("clutch-state");
  clutch.textContent = s.clutch ? "ON" : "off";
  $("clutch").classList.toggle("on", keyClutch);
  $("speed").textContent = `${speed.toFixed(3)} m/s (keys), ${norm(s.velocity).toFixed(3)} m/s now`;
  $("input").textContent = pad.name ? `keyboard, mouse, gamepad (${pad.name})` : "keyboard, mouse";
}

// The heartbeat, every send_period: the node counts a silent page as gone (motion stops, clutch
// released). The gamepad is polled here too.
function heartbeat() {
  pollGamepad();
  send(null);
}

connect();
