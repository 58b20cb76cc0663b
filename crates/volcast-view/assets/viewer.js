// volcast view: the page. Plain JavaScript, no framework, no build step.
//
// Every request it sends is complete (camera and settings), so the server may drop any
// request that a newer one replaces. Frames arrive as binary messages: a 4-byte
// big-endian header length, the JSON header, then the PNG or JPEG bytes.
"use strict";

(() => {
  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(location.search);
  const num = (name, dflt) => {
    const v = parseFloat(params.get(name));
    return Number.isFinite(v) ? v : dflt;
  };

  const DEFAULT_CAMERA = { azimuth: num("az", 30), elevation: num("el", 20), zoom: num("zoom", 1), pan: [0, 0] };
  const state = {
    camera: { ...DEFAULT_CAMERA, pan: [0, 0] },
    size: Math.round(num("size", 512)),
    mode: "dvr",
    shading: params.get("shading") !== "0",
    step: num("step", 1),
    engine: params.get("engine") || null,
    budget: num("budget", 50),
    preset: params.get("preset") || null,
    tf: null, // {name, domain: "absolute", points} once edited
    iso: 0.5, // relative to the value range
    crop: [[0, 1], [0, 1], [0, 1]],
    background: [0, 0, 0],
  };
  let info = null;
  let ws = null;
  let nextId = 1;
  const sentAt = new Map(); // id -> time sent, for round-trip times
  const viewer = {
    state, frames: 0, fullFrames: 0, lastHeader: null, errors: [], saves: 0,
    lastSaveRequest: null, lastSent: 0, connected: false,
  };
  window.volcastViewer = viewer;

  const canvas = $("view");
  const ctx = canvas.getContext("2d");

  function setCanvasSize() {
    canvas.width = state.size;
    canvas.height = state.size;
    canvas.style.width = state.size + "px";
    canvas.style.height = state.size + "px";
    $("readout").style.maxWidth = Math.max(state.size + 2, 420) + "px";
  }

  // ---------- transfer function -------------------------------------------------
  function presetByName(name) {
    return info.presets.find((p) => p.name === name);
  }
  // Control points in data values, for the editor.
  function absolutePoints(tf) {
    const [lo, hi] = info.volume.value_range;
    if (tf.domain === "relative") return tf.points.map((p) => [lo + p[0] * (hi - lo), p[1], p[2], p[3], p[4]]);
    return tf.points.map((p) => p.slice());
  }
  function currentTf() {
    return state.tf || presetByName(state.preset);
  }

  // ---------- requests ------------------------------------------------------------
  function request(interactive, purpose = "view") {
    if (!ws || ws.readyState !== WebSocket.OPEN || !info) return null;
    const msg = {
      type: "render",
      id: nextId++,
      width: state.size,
      height: state.size,
      camera: { azimuth: state.camera.azimuth, elevation: state.camera.elevation, zoom: state.camera.zoom, pan: state.camera.pan },
      mode: state.mode,
      shading: state.shading,
      step: state.step,
      interactive,
      purpose,
      budget_ms: state.budget,
      background: state.background,
    };
    if (state.engine) msg.engine = state.engine;
    if (state.mode === "iso") {
      const [lo, hi] = info.volume.value_range;
      msg.iso_value = lo + state.iso * (hi - lo);
    }
    if (state.crop.some((r) => r[0] > 0 || r[1] < 1)) msg.crop = state.crop;
    if (state.tf) msg.tf = state.tf; else msg.preset = state.preset;
    if (purpose === "view") viewer.lastSent = msg.id;
    sentAt.set(msg.id, performance.now());
    if (sentAt.size > 500) sentAt.delete(sentAt.keys().next().value);
    ws.send(JSON.stringify(msg));
    return msg;
  }
  // While dragging, at most one request per animation frame.
  let scheduled = false;
  function requestSoon() {
    if (scheduled) return;
    scheduled = true;
    requestAnimationFrame(() => { scheduled = false; request(true); });
  }
  viewer.request = request;

  // ---------- frames ------------------------------------------------------------
  const frameTimes = [];
  let received = 0, drawn = 0; // frames decode asynchronously: never draw an older one last
  async function onFrame(buf) {
    const seq = ++received;
    const view = new DataView(buf);
    const n = view.getUint32(0, false);
    const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
    const bytes = new Uint8Array(buf, 4 + n);
    const type = header.format === "png" ? "image/png" : "image/jpeg";
    const blob = new Blob([bytes], { type });
    if (header.quality === "save") {
      saveBlob(blob, header);
      return;
    }
    const bmp = await createImageBitmap(blob);
    if (seq < drawn) { bmp.close(); return; }
    drawn = seq;
    ctx.imageSmoothingEnabled = true;
    ctx.imageSmoothingQuality = "high";
    ctx.drawImage(bmp, 0, 0, canvas.width, canvas.height);
    bmp.close();
    viewer.frames += 1;
    if (header.quality === "full") viewer.fullFrames += 1;
    viewer.lastHeader = header;
    const now = performance.now();
    frameTimes.push(now);
    while (frameTimes.length && now - frameTimes[0] > 1000) frameTimes.shift();
    showReadout(header, now);
  }

  function fmtCount(v) {
    if (v >= 1e9) return (v / 1e9).toFixed(2) + " G";
    if (v >= 1e6) return (v / 1e6).toFixed(2) + " M";
    if (v >= 1e3) return (v / 1e3).toFixed(1) + " k";
    return String(v);
  }
  function showReadout(h, now) {
    const st = h.stats || {};
    const status = $("status");
    status.textContent = h.quality === "full" ? `full ${h.width}×${h.height}` :
      `preview ${h.width}×${h.height}${h.step !== state.step ? `, step ${h.step.toFixed(2)}` : ""}`;
    status.className = "overlay " + h.quality;
    $("r-frame").textContent = `#${viewer.frames} ${h.format}`;
    $("r-render").textContent = `${h.render_ms.toFixed(1)} + ${h.encode_ms.toFixed(1)} ms`;
    const t0 = sentAt.get(h.id);
    $("r-rtt").textContent = t0 !== undefined ? `${(now - t0).toFixed(0)} ms` : "–";
    $("r-fps").textContent = `${frameTimes.length} fps`;
    $("r-engine").textContent = `${st.engine || "?"} · ${st.simd || "?"} · ${st.threads || "?"} threads · k ${st.k_used ?? "–"} · superseded ${h.superseded} · cancelled ${h.cancelled ?? 0}`;
    $("r-work").textContent = `samples ${fmtCount(st.samples_evaluated || 0)} · hash-skipped ${fmtCount(st.samples_skipped_by_hash || 0)} · ` +
      `segments ${fmtCount(st.segments || 0)} · early-ended rays ${fmtCount(st.rays_terminated_early || 0)}`;
  }

  function saveBlob(blob, header) {
    viewer.saves += 1;
    const url = URL.createObjectURL(blob);
    const a = document.createElement("a");
    const c = state.camera;
    a.href = url;
    a.download = `volcast-az${c.azimuth.toFixed(1)}-el${c.elevation.toFixed(1)}.png`;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
    $("status").textContent = `saved ${header.width}×${header.height} PNG`;
  }

  function showError(msg) {
    viewer.errors.push(msg);
    $("error").textContent = msg;
  }

  // ---------- connection ------------------------------------------------------------
  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    ws = new WebSocket(`${proto}//${location.host}/ws`);
    ws.binaryType = "arraybuffer";
    ws.onopen = () => { viewer.connected = true; $("status").textContent = "connected"; };
    ws.onclose = () => {
      viewer.connected = false;
      $("status").textContent = "disconnected — reload the page to reconnect";
      $("status").className = "overlay";
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data !== "string") { onFrame(ev.data); return; }
      const m = JSON.parse(ev.data);
      if (m.type === "info") onInfo(m);
      else if (m.type === "error") showError(m.message);
    };
  }

  function onInfo(m) {
    const first = info === null;
    info = m;
    const v = m.volume;
    $("vol-name").textContent = v.name;
    $("vol-meta").textContent = `${v.dims.join(" × ")} ${v.voxel_type} · values ${fmtNum(v.value_range[0])} … ${fmtNum(v.value_range[1])}`;
    const sel = $("preset");
    sel.innerHTML = "";
    for (const p of m.presets) {
      const o = document.createElement("option");
      o.value = p.name; o.textContent = p.name; o.title = p.about;
      sel.appendChild(o);
    }
    const edited = document.createElement("option");
    edited.value = "(edited)"; edited.textContent = "(edited)"; edited.disabled = true;
    sel.appendChild(edited);
    if (!state.preset || !presetByName(state.preset)) state.preset = m.default_preset;
    sel.value = state.preset;
    const es = $("engine");
    es.innerHTML = "";
    for (const e of m.engines) {
      const o = document.createElement("option");
      o.value = e.name;
      o.textContent = e.name + (e.available ? "" : " (not available)");
      o.disabled = !e.available;
      if (e.note) o.title = e.note;
      es.appendChild(o);
    }
    if (!state.engine) state.engine = m.default_engine;
    es.value = state.engine;
    showIso();
    const st = $("step");
    st.min = Math.log2(Math.max(m.limits.min_step, 0.25));
    st.max = Math.log2(Math.min(m.limits.max_step, 8));
    if (first) {
      $("budget").value = state.budget = params.has("budget") ? state.budget : m.budget_ms;
      drawTf();
      request(false);
    }
  }
  function fmtNum(x) {
    return Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-2 && x !== 0) ? x.toExponential(2) : String(+x.toFixed(3));
  }

  // ---------- camera interaction ------------------------------------------------------
  let drag = null;
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerdown", (e) => {
    canvas.setPointerCapture(e.pointerId);
    drag = { x: e.clientX, y: e.clientY, pan: e.shiftKey || e.button === 2 };
    canvas.classList.add("dragging");
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    const c = state.camera;
    if (drag.pan) {
      const s = 1 / canvas.clientHeight;
      c.pan = [c.pan[0] - dx * s, c.pan[1] + dy * s];
    } else {
      c.azimuth = ((c.azimuth - dx * 0.4) % 360 + 360) % 360;
      c.elevation = Math.max(-89.9, Math.min(89.9, c.elevation + dy * 0.4));
    }
    requestSoon();
  });
  const endDrag = () => {
    if (!drag) return;
    drag = null;
    canvas.classList.remove("dragging");
    request(false); // the mouse stopped: full quality now
  };
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const c = state.camera;
    c.zoom = Math.max(0.05, Math.min(50, c.zoom * Math.exp(-e.deltaY * 0.0015)));
    requestSoon();
  }, { passive: false });
  canvas.addEventListener("dblclick", () => resetView());
  function resetView() {
    state.camera = { ...DEFAULT_CAMERA, pan: [0, 0] };
    request(false);
  }

  // ---------- controls ------------------------------------------------------------
  function showIso() {
    $("iso").disabled = state.mode !== "iso";
    if (info) {
      const [lo, hi] = info.volume.value_range;
      $("iso-out").textContent = fmtNum(lo + state.iso * (hi - lo));
    }
  }
  $("mode").addEventListener("change", (e) => { state.mode = e.target.value; showIso(); request(false); });
  $("iso").addEventListener("input", (e) => { state.iso = +e.target.value; showIso(); requestSoon(); });
  $("iso").addEventListener("change", () => request(false));
  for (const el of document.querySelectorAll("#crop input")) {
    el.addEventListener("input", (e) => {
      const a = +e.target.dataset.axis, end = +e.target.dataset.end;
      const r = state.crop[a];
      r[end] = +e.target.value;
      if (r[0] > r[1]) { r[1 - end] = r[end]; document.querySelector(`#crop input[data-axis="${a}"][data-end="${1 - end}"]`).value = r[end]; }
      requestSoon();
    });
    el.addEventListener("change", () => request(false));
  }
  const shading = $("shading");
  shading.checked = state.shading;
  shading.addEventListener("change", (e) => { state.shading = e.target.checked; request(false); });
  const step = $("step");
  step.value = Math.log2(state.step);
  $("step-out").textContent = state.step.toFixed(2);
  step.addEventListener("input", (e) => {
    state.step = +Math.pow(2, +e.target.value).toFixed(3);
    $("step-out").textContent = state.step.toFixed(2);
    requestSoon();
  });
  step.addEventListener("change", () => request(false));
  $("engine").addEventListener("change", (e) => { state.engine = e.target.value; request(false); });
  const size = $("size");
  if (![...size.options].some((o) => +o.value === state.size)) {
    const o = document.createElement("option");
    o.value = state.size; o.textContent = `${state.size} × ${state.size}`;
    size.appendChild(o);
  }
  size.value = state.size;
  size.addEventListener("change", (e) => { state.size = +e.target.value; setCanvasSize(); request(false); });
  $("budget").addEventListener("change", (e) => {
    const b = +e.target.value;
    if (Number.isFinite(b) && b >= 5 && b <= 2000) { state.budget = b; request(false); }
  });
  $("preset").addEventListener("change", (e) => {
    state.preset = e.target.value;
    state.tf = null;
    drawTf();
    request(false);
  });
  $("reset").addEventListener("click", resetView);
  $("save").addEventListener("click", () => {
    const msg = request(false, "save");
    viewer.lastSaveRequest = msg;
  });

  // ---------- transfer-function editor ----------------------------------------------
  const tfc = $("tf");
  const tctx = tfc.getContext("2d");
  const strip = $("tf-strip").getContext("2d");
  let tfDrag = -1;
  const X = (v) => { const [lo, hi] = info.volume.value_range; return ((v - lo) / ((hi - lo) || 1)) * tfc.width; };
  const V = (x) => { const [lo, hi] = info.volume.value_range; return lo + (x / tfc.width) * ((hi - lo) || 1); };
  const Y = (a) => tfc.height - 4 - Math.sqrt(a) * (tfc.height - 8);
  const A = (y) => Math.max(0, Math.min(1, ((tfc.height - 4 - y) / (tfc.height - 8)) ** 2 * Math.sign(tfc.height - 4 - y)));
  function editorPoints() {
    const tf = currentTf();
    return tf ? absolutePoints(tf) : [];
  }
  function drawTf() {
    if (!info) return;
    const w = tfc.width, h = tfc.height;
    tctx.clearRect(0, 0, w, h);
    const counts = info.histogram.counts;
    const maxLog = Math.log1p(Math.max(...counts));
    tctx.fillStyle = "#3a414f";
    const bw = w / counts.length;
    counts.forEach((c, i) => {
      const bh = maxLog > 0 ? (Math.log1p(c) / maxLog) * (h - 6) : 0;
      tctx.fillRect(i * bw, h - bh, Math.max(1, bw - 0.5), bh);
    });
    const pts = editorPoints();
    tctx.strokeStyle = "#e8ecf2";
    tctx.lineWidth = 1.5;
    tctx.beginPath();
    tctx.moveTo(0, Y(pts.length ? pts[0][4] : 0));
    for (const p of pts) tctx.lineTo(X(p[0]), Y(p[4]));
    tctx.lineTo(w, Y(pts.length ? pts[pts.length - 1][4] : 0));
    tctx.stroke();
    for (const p of pts) {
      tctx.fillStyle = `rgb(${p[1] * 255},${p[2] * 255},${p[3] * 255})`;
      tctx.strokeStyle = "#fff";
      tctx.beginPath();
      tctx.arc(X(p[0]), Y(p[4]), 4.5, 0, 2 * Math.PI);
      tctx.fill();
      tctx.stroke();
    }
    // Colour strip: the transfer function's colour, shown at full strength where it is opaque.
    const sw = strip.canvas.width;
    for (let x = 0; x < sw; x++) {
      const c = evalTf(pts, V((x + 0.5) * tfc.width / sw));
      const k = Math.min(1, Math.sqrt(c[3]) * 2);
      strip.fillStyle = `rgb(${c[0] * 255 * k},${c[1] * 255 * k},${c[2] * 255 * k})`;
      strip.fillRect(x, 0, 1, strip.canvas.height);
    }
  }
  function evalTf(pts, v) {
    if (!pts.length) return [0, 0, 0, 0];
    if (v <= pts[0][0]) return pts[0].slice(1);
    const last = pts[pts.length - 1];
    if (v >= last[0]) return last.slice(1);
    let i = 1;
    while (pts[i][0] <= v) i++;
    const a = pts[i - 1], b = pts[i], t = (v - a[0]) / ((b[0] - a[0]) || 1);
    return [1, 2, 3, 4].map((c) => a[c] + (b[c] - a[c]) * t);
  }
  function setEdited(pts) {
    state.tf = { name: "edited", domain: "absolute", points: pts };
    $("preset").value = "(edited)";
    drawTf();
  }
  function hit(pts, e) {
    const r = tfc.getBoundingClientRect();
    const x = (e.clientX - r.left) * (tfc.width / r.width), y = (e.clientY - r.top) * (tfc.height / r.height);
    let best = -1, bestD = 8;
    pts.forEach((p, i) => {
      const d = Math.hypot(X(p[0]) - x, Y(p[4]) - y);
      if (d < bestD) { bestD = d; best = i; }
    });
    return { i: best, x, y };
  }
  tfc.addEventListener("contextmenu", (e) => {
    e.preventDefault();
    if (!info) return;
    const pts = editorPoints();
    const h = hit(pts, e);
    if (h.i >= 0 && pts.length > 2) { pts.splice(h.i, 1); setEdited(pts); request(false); }
  });
  tfc.addEventListener("dblclick", (e) => {
    if (!info) return;
    const pts = editorPoints();
    const h = hit(pts, e);
    if (h.i >= 0 || pts.length >= info.limits.max_tf_points) return;
    const v = V(h.x);
    const c = evalTf(pts, v);
    const p = [v, c[0], c[1], c[2], A(h.y)];
    let at = pts.findIndex((q) => q[0] > v);
    if (at < 0) at = pts.length;
    pts.splice(at, 0, p);
    setEdited(pts);
    request(false);
  });
  tfc.addEventListener("pointerdown", (e) => {
    if (!info || e.button !== 0) return;
    const h = hit(editorPoints(), e);
    if (h.i < 0) return;
    tfDrag = h.i;
    tfc.setPointerCapture(e.pointerId);
  });
  tfc.addEventListener("pointermove", (e) => {
    if (tfDrag < 0) return;
    const pts = editorPoints();
    const h = hit(pts, e);
    const lo = tfDrag > 0 ? pts[tfDrag - 1][0] : -Infinity;
    const hi = tfDrag < pts.length - 1 ? pts[tfDrag + 1][0] : Infinity;
    const [vlo, vhi] = info.volume.value_range;
    pts[tfDrag][0] = Math.max(lo, Math.min(hi, Math.max(vlo, Math.min(vhi, V(h.x)))));
    pts[tfDrag][4] = A(h.y);
    setEdited(pts);
    requestSoon();
  });
  const endTfDrag = () => { if (tfDrag >= 0) { tfDrag = -1; request(false); } };
  tfc.addEventListener("pointerup", endTfDrag);
  tfc.addEventListener("pointercancel", endTfDrag);

  setCanvasSize();
  connect();
})();
