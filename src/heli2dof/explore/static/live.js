// heli2dof live: polls the dashboard's process for the newest samples and timing,
// plots the last seconds of the run, and sends STOP.
"use strict";

const L = {
  count: 0,          // samples received
  columns: [],
  data: null,        // column arrays of the samples shown
  polls: [],         // times (ms) of answered polls, for the update rate
  updates: 0,        // answered polls that brought samples
  done: false,
  stopSent: false,
  plots: [],
  windowS: 20,
};
window.live = L;

const LIVE_PANELS = [
  { title: "angles (deg)", lines: [["pitch_rad", "pitch", COLORS[0]], ["pitch_ref_rad", "pitch ref", COLORS[0], true],
    ["yaw_rad", "yaw", COLORS[1]], ["yaw_ref_rad", "yaw ref", COLORS[1], true]] },
  { title: "voltage (V)", lines: [["v_pitch_V", "V pitch", COLORS[0]], ["v_yaw_V", "V yaw", COLORS[1]]] },
];

function makePlots() {
  const box = document.getElementById("plots-live");
  const width = Math.max(400, box.clientWidth - 10);
  L.plots = LIVE_PANELS.map((panel) => new uPlot({
    width,
    height: 240,
    title: panel.title,
    scales: { x: { time: false } },
    series: [{ label: "t (s)" }, ...panel.lines.map(([, label, stroke, thin]) => ({
      label,
      stroke,
      width: thin ? 1 : 1.5,
      dash: thin ? [4, 3] : undefined,
      points: { show: false },
    }))],
    axes: [{}, { size: 50 }],
  }, [[], ...panel.lines.map(() => [])], box));
}

function append(body) {
  if (!L.data) {
    L.columns = body.columns;
    L.data = body.columns.map(() => []);
  }
  const keep = Math.ceil(L.windowS / (body.sample_time_s * body.stride));
  for (const row of body.rows) row.forEach((v, i) => L.data[i].push(v));
  const extra = L.data[0].length - keep;
  if (extra > 0) L.data.forEach((col) => col.splice(0, extra));
  L.count = body.count;
  LIVE_PANELS.forEach((panel, i) => {
    const cols = [0, ...panel.lines.map(([name]) => L.columns.indexOf(name))];
    L.plots[i].setData(cols.map((c) => L.data[c]));
  });
}

const TIMING_ROWS = [
  ["samples", "samples", 1, ""],
  ["deadlines_missed", "deadlines missed", 1, ""],
  ["period_mean_s", "mean period", 1e3, " ms"],
  ["jitter_p50_s", "jitter p50", 1e3, " ms"],
  ["jitter_p99_s", "jitter p99", 1e3, " ms"],
  ["jitter_max_s", "jitter max", 1e3, " ms"],
  ["compute_p50_s", "compute p50", 1e3, " ms"],
  ["compute_p99_s", "compute p99", 1e3, " ms"],
];

function showTiming(timing, rate) {
  const table = document.getElementById("timing");
  table.replaceChildren();
  for (const [key, label, scale, unit] of TIMING_ROWS) {
    const tr = table.insertRow();
    tr.dataset.key = key;
    tr.insertCell().textContent = label;
    const v = timing[key];
    tr.insertCell().textContent = v === null || v === undefined ? "—" : fmt(v * scale) + unit;
  }
  const tr = table.insertRow();
  tr.dataset.key = "updates_hz";
  tr.insertCell().textContent = "page updates";
  tr.insertCell().textContent = `${rate.toFixed(1)} /s`;
}

function updateRate() {
  const now = performance.now();
  L.polls = L.polls.filter((t) => now - t < 2000);
  return L.polls.length / 2;
}

async function poll() {
  const began = performance.now();
  let body;
  try {
    const response = await api(`/api/live?since=${L.count}`);
    if (!response.ok) throw new Error(`${response.status} ${await response.text()}`);
    body = await response.json();
  } catch (exc) {
    document.getElementById("status").textContent = L.done ? "run over" : `no answer (${exc.message})`;
    if (!L.done) setTimeout(poll, 500);
    return;
  }
  L.polls.push(performance.now());
  if (body.rows.length) {
    L.updates += 1;
    append(body);
  }
  const rate = updateRate();
  showTiming(body.timing, rate);
  const planned = body.samples_planned * body.sample_time_s;
  const t = body.count ? (body.count - 1) * body.sample_time_s : 0;
  document.getElementById("status").textContent =
    `t = ${t.toFixed(2)} s of ${planned.toFixed(1)} s, ${body.count} samples, ${rate.toFixed(0)} updates/s`;
  if (body.done) {
    L.done = true;
    L.result = body.result;
    const reason = body.result && body.result.stop_reason;
    document.getElementById("run-state").textContent = reason ? `stopped: ${reason}; 0 V sent` : "run complete";
    document.getElementById("stop").disabled = true;
    if (body.result) showTiming(body.result, rate);
    return;
  }
  setTimeout(poll, Math.max(0, body.poll_ms - (performance.now() - began)));
}

async function stop() {
  const button = document.getElementById("stop");
  button.disabled = true;
  const response = await api("/api/stop", {});
  L.stopSent = response.ok;
  document.getElementById("run-state").textContent = response.ok ? "STOP sent…" : `STOP refused: ${response.status}`;
  if (!response.ok) button.disabled = false;
}

document.getElementById("stop").addEventListener("click", stop);
makePlots();
poll();
