// The study page: screens led by the server over a websocket, the road drawn at display rate,
// the driver's input (Gamepad API or keyboard) sent as physical controls tagged with the step.
"use strict";

const $ = (id) => document.getElementById(id);
const SEND_EVERY_MS = 20;

const app = {
  ws: null,
  participant: "",
  world: null,
  stepMs: 1000,
  steps: 0,
  plan: [],
  label: "",
  likertIds: [],       // the ids of the questionnaire on screen, as the server sent them
  episode: 0,
  episodes: 0,
  driving: false,
  step: -1,
  stepAt: 0,           // performance.now() when the current step arrived
  state: null,         // s^t from the server
  robotControl: { steer: 0, accel: 0 },
  human: null,         // the locally integrated human car (display)
  offset: { robot: null, human: null, at: 0 },
  countdownEnd: 0,
  lastSent: 0,
  lastStepArrival: 0,
  lagUntil: 0,
};

// ---------------------------------------------------------------- screens
function show(id) {
  for (const s of document.querySelectorAll(".screen")) s.classList.toggle("on", s.id === id);
}
function errorBar(msg) {
  const bar = $("error-bar");
  bar.textContent = msg;
  bar.style.display = "block";
  clearTimeout(errorBar.timer);
  errorBar.timer = setTimeout(() => (bar.style.display = "none"), 5000);
}

// ---------------------------------------------------------------- input
const keys = new Set();
const keyboard = { steer: 0, pedal: 0 };
window.addEventListener("keydown", (e) => {
  if (["ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown", " "].includes(e.key) && app.driving) e.preventDefault();
  keys.add(e.key.length === 1 ? e.key.toLowerCase() : e.key);
});
window.addEventListener("keyup", (e) => keys.delete(e.key.length === 1 ? e.key.toLowerCase() : e.key));
// A window that loses the focus (another window clicked or brought in front of it) lets go of
// the keys held; while it shows the road the page is no longer driven, so the server
// interrupts the episode and has it driven again, as for a hidden page.
window.addEventListener("blur", () => {
  keys.clear();
  if ($("drive").classList.contains("on")) send({ type: "unfocused" });
});

// Keys move a normalised steering and pedal (-1..1) toward their target at a limited rate,
// and let them return to 0, so the keyboard gives a continuous signal.
function updateKeyboard(dtSec) {
  const left = keys.has("ArrowLeft") || keys.has("a");
  const right = keys.has("ArrowRight") || keys.has("d");
  const up = keys.has("ArrowUp") || keys.has("w");
  const down = keys.has("ArrowDown") || keys.has("s");
  const approach = (v, target, rate) => {
    const d = target - v;
    const stepMax = rate * dtSec;
    return Math.abs(d) <= stepMax ? target : v + Math.sign(d) * stepMax;
  };
  const steerTarget = (left ? 1 : 0) - (right ? 1 : 0);
  keyboard.steer = approach(keyboard.steer, steerTarget, steerTarget === 0 ? 4 : 2);
  const pedalTarget = (up ? 1 : 0) - (down ? 1 : 0);
  keyboard.pedal = approach(keyboard.pedal, pedalTarget, pedalTarget === 0 ? 4 : 3);
}

const PAD_DEFAULTS = {
  steerAxis: 0, throttleAxis: 2, brakeAxis: 3, invertSteer: false, invertPedals: true, use: true,
  steerMin: -1, steerMax: 1, throttleRest: null, throttleFull: null, brakeRest: null, brakeFull: null,
};
function loadPad() {
  try {
    return Object.assign({}, PAD_DEFAULTS, JSON.parse(localStorage.getItem("bait-gamepad") || "{}"));
  } catch (_) {
    return Object.assign({}, PAD_DEFAULTS);
  }
}
let pad = loadPad();
function savePad() {
  try { localStorage.setItem("bait-gamepad", JSON.stringify(pad)); } catch (_) { /* private mode */ }
}

function gamepad() {
  const pads = navigator.getGamepads ? navigator.getGamepads() : [];
  for (const p of pads || []) if (p && p.connected !== false && p.axes && p.axes.length) return p;
  return null;
}

// A pedal's pressure 0..1 from its axis: calibrated rest/full values when known, otherwise
// the axis range (-1..1), inverted when the pedals read +1 at rest.
function pedalValue(p, axis, rest, full) {
  const v = p.axes[axis];
  if (typeof v !== "number" || !isFinite(v)) return 0;
  let r = rest, f = full;
  if (r === null || f === null || r === f) {
    r = pad.invertPedals ? 1 : -1;
    f = -r;
  }
  return Math.min(1, Math.max(0, (v - r) / (f - r)));
}

// The normalised (steer, pedal) of the gamepad, or null without one.
function readGamepad() {
  if (!pad.use) return null;
  const p = gamepad();
  if (!p) return null;
  const raw = p.axes[pad.steerAxis];
  let s = 0;
  if (typeof raw === "number" && isFinite(raw)) {
    const mid = (pad.steerMin + pad.steerMax) / 2;
    const half = (pad.steerMax - pad.steerMin) / 2 || 1;
    s = Math.min(1, Math.max(-1, (raw - mid) / half));
  }
  // Turning the wheel right reads positive on the axis; the model's steering is positive left.
  const steer = pad.invertSteer ? s : -s;
  const pedal = pedalValue(p, pad.throttleAxis, pad.throttleRest, pad.throttleFull) -
    pedalValue(p, pad.brakeAxis, pad.brakeRest, pad.brakeFull);
  return { steer, pedal };
}

function currentInput() {
  return readGamepad() || { steer: keyboard.steer, pedal: keyboard.pedal };
}

function physicalInput() {
  const n = currentInput();
  const w = app.world || { steer_max: 0.5, accel_max: 0.5 };
  return { steer: n.steer * w.steer_max, accel: n.pedal * w.accel_max };
}

function deviceStatus() {
  const p = gamepad();
  $("device-status").textContent = p && pad.use
    ? `Input: ${p.id} (steering axis ${pad.steerAxis}, throttle ${pad.throttleAxis}, brake ${pad.brakeAxis}).`
    : "Input: keyboard (arrows or W A S D).";
}

// ---------------------------------------------------------------- calibration
const cal = { stage: 0, min: [], max: [], rest: [] };
function calRefresh() {
  const p = gamepad();
  $("axes").textContent = p
    ? `${p.id}\n` + p.axes.map((v, i) => `axis ${i}: ${v.toFixed(3)}`).join("\n")
    : "no gamepad detected: press a pedal or turn the wheel";
  if (p && cal.stage === 1) {
    p.axes.forEach((v, i) => {
      cal.min[i] = Math.min(cal.min[i] ?? v, v);
      cal.max[i] = Math.max(cal.max[i] ?? v, v);
    });
  }
}
function calFields() {
  $("steer-axis").value = pad.steerAxis;
  $("throttle-axis").value = pad.throttleAxis;
  $("brake-axis").value = pad.brakeAxis;
  $("invert-steer").checked = pad.invertSteer;
  $("invert-pedals").checked = pad.invertPedals;
  $("use-gamepad").checked = pad.use;
}
function calReadFields() {
  const int = (id, d) => { const v = parseInt($(id).value, 10); return Number.isFinite(v) && v >= 0 ? v : d; };
  pad.steerAxis = int("steer-axis", pad.steerAxis);
  pad.throttleAxis = int("throttle-axis", pad.throttleAxis);
  pad.brakeAxis = int("brake-axis", pad.brakeAxis);
  pad.invertSteer = $("invert-steer").checked;
  pad.invertPedals = $("invert-pedals").checked;
  pad.use = $("use-gamepad").checked;
}
// Stages: 1 turn the wheel to both stops; 2 release the pedals; 3 press the throttle; 4 press the brake.
function calNext() {
  const p = gamepad();
  if (!p) { errorBar("No gamepad: connect the wheel, then press a pedal so the browser sees it."); return; }
  const moved = (ref) => {
    let best = -1, delta = 0;
    p.axes.forEach((v, i) => { const d = Math.abs(v - ref[i]); if (d > delta) { delta = d; best = i; } });
    return best;
  };
  if (cal.stage === 0) {
    cal.min = []; cal.max = []; cal.stage = 1;
    $("cal-instruction").textContent = "Turn the wheel to the left stop, then to the right stop, then press Next.";
  } else if (cal.stage === 1) {
    let best = 0, range = -1;
    cal.max.forEach((mx, i) => { if (mx - cal.min[i] > range) { range = mx - cal.min[i]; best = i; } });
    pad.steerAxis = best; pad.steerMin = cal.min[best]; pad.steerMax = cal.max[best];
    cal.stage = 2;
    $("cal-instruction").textContent = "Centre the wheel and release both pedals, then press Next.";
  } else if (cal.stage === 2) {
    cal.rest = p.axes.slice(); cal.stage = 3;
    $("cal-instruction").textContent = "Press the throttle fully and hold it, then press Next.";
  } else if (cal.stage === 3) {
    const a = moved(cal.rest);
    pad.throttleAxis = a; pad.throttleRest = cal.rest[a]; pad.throttleFull = p.axes[a];
    cal.stage = 4;
    $("cal-instruction").textContent = "Release the throttle, press the brake fully and hold it, then press Next.";
  } else {
    const a = moved(cal.rest);
    pad.brakeAxis = a; pad.brakeRest = cal.rest[a]; pad.brakeFull = p.axes[a];
    pad.use = true; cal.stage = 0;
    $("cal-instruction").textContent = "Calibrated. Check the values below, then press Done.";
  }
  $("cal-next").textContent = cal.stage === 0 ? "Calibrate: begin" : "Next";
  savePad(); calFields();
}

// ---------------------------------------------------------------- kinematics (as the server)
function bicycle(s, c, dt, p) {
  const steer = Math.max(-p.steer_max, Math.min(p.steer_max, c.steer));
  const accel = Math.max(-p.accel_max, Math.min(p.accel_max, c.accel));
  const lr = 0.5 * app.world.car_length;
  const beta = Math.atan(0.5 * Math.tan(steer));
  const vNew = Math.max(p.v_min, Math.min(p.v_max, s.v + (accel - app.world.friction) * dt));
  const thetaNew = s.theta + ((s.v + vNew) / lr) * Math.sin(beta) * dt / 2;
  const dir = 0.5 * (s.theta + thetaNew) + beta;
  const dist = 0.5 * (s.v + vNew) * dt;
  return { x: s.x + dist * Math.cos(dir), y: s.y + dist * Math.sin(dir), theta: thetaNew, v: vNew };
}
// The robot holds its control for the step: its display position τ into the step.
function robotAt(tau) {
  const w = app.world;
  const p = { steer_max: 10, accel_max: 10, v_min: -1e9, v_max: 1e9 };
  // Bounds are the server's business; the robot's control is already within them.
  const n = Math.max(1, Math.ceil(tau / (w.dt / 10)));
  let s = app.state.robot;
  for (let i = 0; i < n; i++) s = bicycle(s, app.robotControl, tau / n, p);
  return s;
}

// ---------------------------------------------------------------- drawing
const canvas = $("road");
const ctx = canvas.getContext("2d");
function drawCar(s, color, scale, cx, cy, refX, refY) {
  const w = app.world;
  const px = cx - (s.y - refY) * scale;
  const py = cy - (s.x - refX) * scale;
  ctx.save();
  ctx.translate(px, py);
  ctx.rotate(-s.theta);
  ctx.fillStyle = color;
  ctx.fillRect(-w.car_width * scale / 2, -w.car_length * scale / 2, w.car_width * scale, w.car_length * scale);
  ctx.fillStyle = "rgba(255,255,255,0.85)";
  ctx.fillRect(-w.car_width * scale / 2 + 3, -w.car_length * scale / 2 + 3, w.car_width * scale - 6, w.car_length * scale * 0.18);
  ctx.restore();
}
const lerp = (a, b, k) => ({ x: a.x + (b.x - a.x) * k, y: a.y + (b.y - a.y) * k, theta: a.theta + (b.theta - a.theta) * k, v: a.v + (b.v - a.v) * k });

function draw() {
  requestAnimationFrame(draw);
  if (!$("drive").classList.contains("on") || !app.world || !app.state) return;
  const dpr = window.devicePixelRatio || 1;
  if (canvas.width !== canvas.clientWidth * dpr || canvas.height !== canvas.clientHeight * dpr) {
    canvas.width = canvas.clientWidth * dpr;
    canvas.height = canvas.clientHeight * dpr;
  }
  const W = canvas.width, H = canvas.height, w = app.world;
  const now = performance.now();
  const tau = app.driving ? Math.min(1, (now - app.stepAt) / app.stepMs) * w.dt : 0;
  let robot = app.driving ? robotAt(tau) : app.state.robot;
  let human = app.human || app.state.human;
  // Corrections from the server's state fade out over 150 ms instead of jumping.
  const fade = Math.max(0, 1 - (now - app.offset.at) / 150);
  if (fade > 0 && app.offset.robot) {
    robot = lerp(robot, app.offset.robot, fade);
    human = lerp(human, app.offset.human, fade);
  }
  app.display = { robot, human };
  const scale = Math.min(W / ((w.road_y_max - w.road_y_min) * 1.6), H / 60);
  const refY = (w.road_y_max + w.road_y_min) / 2, refX = human.x + H / scale * 0.25;
  const cx = W / 2, cy = H / 2;
  ctx.fillStyle = "#3f6b3a";
  ctx.fillRect(0, 0, W, H);
  const left = cx - (w.road_y_max - refY) * scale, right = cx - (w.road_y_min - refY) * scale;
  ctx.fillStyle = "#4a4f57";
  ctx.fillRect(left, 0, right - left, H);
  ctx.fillStyle = "#f2f2f2";
  ctx.fillRect(left - 3, 0, 3, H);
  ctx.fillRect(right, 0, 3, H);
  // Lane dividers, dashed, moving with the road.
  ctx.strokeStyle = "#f2f2f2";
  ctx.lineWidth = Math.max(2, scale * 0.25);
  ctx.setLineDash([3 * scale, 3 * scale]);
  ctx.lineDashOffset = -((human.x * scale) % (6 * scale));
  for (let y = w.road_y_min + w.lane_width; y < w.road_y_max - 1e-9; y += w.lane_width) {
    const x = cx - (y - refY) * scale;
    ctx.beginPath(); ctx.moveTo(x, H); ctx.lineTo(x, 0); ctx.stroke();
  }
  ctx.setLineDash([]);
  drawCar(robot, "#d9534f", scale, cx, cy, refX, refY);
  drawCar(human, "#3f7fd9", scale, cx, cy, refX, refY);
  $("hud-speed").textContent = human.v.toFixed(2);
  const left_ms = app.countdownEnd - now;
  const cd = $("countdown");
  if (left_ms > 0) { cd.style.display = "flex"; cd.textContent = Math.ceil(left_ms / 1000); } else cd.style.display = "none";
  $("lag-warning").style.display = now < app.lagUntil ? "block" : "none";
}
requestAnimationFrame(draw);

// ---------------------------------------------------------------- the input loop
let lastTick = performance.now();
setInterval(() => {
  const now = performance.now();
  const dtSec = Math.min(0.1, (now - lastTick) / 1000);
  lastTick = now;
  updateKeyboard(dtSec);
  if ($("calibration").classList.contains("on")) calRefresh();
  if (!app.driving || !app.world || !app.human) return;
  const u = physicalInput();
  // The human car follows the input locally; the server's state corrects it each step.
  app.human = bicycle(app.human, u, dtSec * app.world.dt * 1000 / app.stepMs, app.world);
  if (now - app.lastSent >= SEND_EVERY_MS) {
    app.lastSent = now;
    send({ type: "input", step: app.step, t: now - app.stepAt, steer: u.steer, accel: u.accel });
  }
}, 10);

// ---------------------------------------------------------------- protocol
function send(m) {
  if (app.ws && app.ws.readyState === WebSocket.OPEN) app.ws.send(JSON.stringify(m));
}

function onStep(m) {
  const now = performance.now();
  if (app.lastStepArrival && now - app.lastStepArrival > app.stepMs * 1.5 + 50) app.lagUntil = now + 2000;
  if (m.latency_ms > Math.max(50, app.stepMs * 0.25)) app.lagUntil = now + 2000;
  app.lastStepArrival = now;
  if (app.display) app.offset = { robot: app.display.robot, human: app.display.human, at: now };
  app.state = m.state;
  app.robotControl = m.robot_control;
  app.human = Object.assign({}, m.state.human);
  app.step = m.step;
  app.stepAt = now;
  app.driving = true;
  const u = physicalInput();
  app.lastSent = now;
  send({ type: "input", step: m.step, t: 0, steer: u.steer, accel: u.accel });
}

const handlers = {
  need_demographics() { show("demographics"); $("gender").focus(); },
  welcome(m) {
    app.world = m.world; app.stepMs = m.step_ms; app.steps = m.steps; app.plan = m.plan;
  },
  ready(m) {
    $("ready-title").textContent = m.block === 0 ? "Practice" : m.label;
    $("ready-text").textContent = m.block === 0
      ? "First, one practice episode. You drive the blue car on the lower lane; another vehicle shares the road."
      : `Next: ${m.label}. You will drive ${app.plan[m.block].episodes} episodes with it.`;
    deviceStatus();
    show("ready");
  },
  episode(m) {
    app.label = m.label; app.episode = m.episode; app.episodes = m.episodes;
    $("hud-label").textContent = m.label;
    $("hud-episode").textContent = `${m.episode + 1}/${m.episodes}`;
    app.state = m.state; app.human = Object.assign({}, m.state.human); app.display = null;
    app.offset = { robot: null, human: null, at: 0 };
    app.driving = false; app.lastStepArrival = 0;
    app.countdownEnd = performance.now() + m.countdown_ms;
    show("drive");
    // An episode that begins behind another tab or window, or in a window that lost the
    // focus after Start (a click elsewhere while the session was rebuilt), would not be
    // driven.
    if (document.visibilityState === "hidden") send({ type: "hidden" });
    else if (!document.hasFocus()) send({ type: "unfocused" });
  },
  step: onStep,
  interrupted(m) {
    app.driving = false;
    $("ready-title").textContent = `${m.label}: episode ${m.episode + 1} stopped`;
    $("ready-text").textContent = `${m.message}. Press Start when you are ready to drive it again.`;
    deviceStatus();
    show("ready");
  },
  episode_end(m) {
    app.driving = false; app.state = m.state; app.human = Object.assign({}, m.state.human);
    send({ type: "episode_done" });
  },
  likert(m) {
    app.driving = false;
    $("likert-title").textContent = `About ${m.label}`;
    const box = $("likert-items");
    box.innerHTML = "";
    app.likertIds = m.items.map(([id]) => id);
    for (const [id, text] of m.items) {
      const div = document.createElement("div");
      div.className = "item";
      div.innerHTML = `<div>${text.replace(/</g, "&lt;")}</div><div class="scale"><span class="ends">Strongly disagree</span>` +
        [1, 2, 3, 4, 5, 6, 7].map((v) => `<label><input type="radio" name="${id}" value="${v}">${v}</label>`).join("") +
        `<span class="ends">Strongly agree</span></div>`;
      box.appendChild(div);
    }
    $("comment").value = "";
    show("likert");
  },
  break(m) { app.driving = false; $("break-next").textContent = m.next_label; show("break"); },
  done() { app.driving = false; show("done"); },
  refused(m) { app.driving = false; $("refused-message").textContent = m.message; show("refused"); },
  // The server serves as many connections as it can: nothing was opened.
  busy(m) { handlers.refused(m); },
  error(m) { errorBar(m.message); },
};

function connect() {
  // A second click or Enter before the server answered would open a second socket, which the
  // server refuses as a second tab, and the page would show that refusal over the live session.
  if (app.ws && app.ws.readyState <= WebSocket.OPEN) return;
  const id = $("participant").value.trim();
  if (!id) { errorBar("Enter the participant id."); return; }
  app.participant = id;
  const ws = new WebSocket(`ws://${location.host}/ws`);
  app.ws = ws;
  ws.onopen = () => send({ type: "hello", participant: id, user_agent: navigator.userAgent });
  ws.onmessage = (ev) => {
    if (ws !== app.ws) return;
    let m;
    try { m = JSON.parse(ev.data); } catch (_) { return; }
    const h = handlers[m.type];
    if (h) h(m);
  };
  ws.onclose = () => {
    if (ws !== app.ws) return;
    if (!$("done").classList.contains("on") && !$("refused").classList.contains("on")) {
      app.driving = false;
      $("refused-message").textContent = "The connection to the server was lost. Reload the page and enter the same participant id to go on where you left.";
      show("refused");
    }
  };
}

// A page hidden while it shows the road (another tab or window in front of it) is not being
// driven: the server interrupts the episode and has it driven again.
document.addEventListener("visibilitychange", () => {
  if (document.visibilityState === "hidden" && $("drive").classList.contains("on")) send({ type: "hidden" });
});

$("connect").onclick = connect;
$("participant").addEventListener("keydown", (e) => { if (e.key === "Enter") connect(); });
$("demo-submit").onclick = () => {
  // An empty field is no age (Number("") is 0).
  const ageText = $("age").value.trim();
  const age = ageText === "" ? NaN : Number(ageText);
  const gender = $("gender").value.trim();
  const av = $("av").value;
  if (!gender || !Number.isInteger(age) || age < 0 || age > 120 || !av) {
    errorBar("Please fill in gender, age (whole years) and prior experience.");
    return;
  }
  send({ type: "demographics", gender, age, av_experience: av });
};
$("start").onclick = () => send({ type: "start" });
$("break-continue").onclick = () => send({ type: "start" });
$("likert-submit").onclick = () => {
  const value = (id) => { const r = document.querySelector(`input[name="${id}"]:checked`); return r ? Number(r.value) : null; };
  const answers = {};
  for (const id of app.likertIds) {
    answers[id] = value(id);
    if (answers[id] === null) { errorBar("Please answer every statement."); return; }
  }
  send(Object.assign({ type: "likert", comment: $("comment").value }, answers));
};
$("calibrate-open").onclick = () => { calFields(); show("calibration"); };
$("cal-next").onclick = calNext;
$("cal-done").onclick = () => { calReadFields(); savePad(); deviceStatus(); show("ready"); };
window.addEventListener("gamepadconnected", deviceStatus);
