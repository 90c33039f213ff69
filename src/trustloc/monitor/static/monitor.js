/* trustloc monitor page: ENU map around the receiver, senders, time slider, WebSocket.
   Everything is drawn on a canvas from the monitor's own API; no external resources. */
"use strict";
(function () {
  const TAIL_S = 60;
  const state = { rx: null, drones: {}, tracks: {}, tMin: null, tMax: null, view: null };
  const $ = (id) => document.getElementById(id);
  const canvas = $("map"), ctx = canvas.getContext("2d");
  const R = 6378137.0, DEG = Math.PI / 180;

  function enu(lat, lon) {
    const rx = state.rx;
    return [(lon - rx.lon_deg) * DEG * R * Math.cos(rx.lat_deg * DEG),
            (lat - rx.lat_deg) * DEG * R];
  }
  function trust(d) {
    const f = d.flags || {};
    if (f.rssi_range) return "bad";            // the windowed TAD reputation flagged it
    return Object.keys(f).length ? "warn" : "ok";
  }
  const COLOURS = { ok: "#1f8f4e", warn: "#e09a00", bad: "#d42a2a" };
  const esc = (s) => String(s === null || s === undefined ? "" : s)
    .replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;",
                                   "'": "&#39;" }[c]));

  async function getJSON(url) {
    const r = await fetch(url);
    if (!r.ok) throw new Error(url + ": " + r.status);
    return r.json();
  }

  function addPoint(sid, p) {
    const tr = state.tracks[sid] || (state.tracks[sid] = []);
    if (tr.length && tr[tr.length - 1].t_s >= p.t_s) return;
    tr.push(p);
    if (state.tMin === null || p.t_s < state.tMin) state.tMin = p.t_s;
    if (state.tMax === null || p.t_s > state.tMax) state.tMax = p.t_s;
  }

  async function load() {
    const cfg = await getJSON("/api/config");
    $("source").textContent = cfg.source;
    const drones = await getJSON("/api/drones");
    for (const d of drones) state.drones[d.sender_id] = d;
    if (cfg.receiver) state.rx = cfg.receiver;
    else {
      const d0 = drones.find((d) => d.lat_deg !== null);
      state.rx = d0 ? { lat_deg: d0.lat_deg, lon_deg: d0.lon_deg, alt_m: 0 } :
        { lat_deg: 0, lon_deg: 0, alt_m: 0 };
    }
    await Promise.all(drones.map(async (d) => {
      const t = await getJSON("/api/drones/" + encodeURIComponent(d.sender_id) +
                              "/track?limit=20000");
      for (const p of t.points) addPoint(d.sender_id, p);
    }));
    refreshStats();
    render();
    connect();
  }

  async function refreshStats() {
    try {
      const [h, s] = await Promise.all([getJSON("/api/health"), getJSON("/api/stats")]);
      $("health").textContent = (h.replay ? "replay " + h.replay + " · " : "") +
        h.messages + " messages";
      const m = s.messages;
      $("stats").textContent = Object.keys(m).map((k) => k + " " + m[k]).join(" · ") +
        " · frames " + s.frames.read + " (not Remote ID " + s.frames.non_odid +
        ", malformed " + s.frames.malformed + ")";
    } catch (e) { /* the next refresh tries again */ }
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss://" : "ws://";
    const ws = new WebSocket(proto + location.host + "/ws");
    ws.onopen = () => { $("ws").textContent = "live"; $("ws").classList.add("on"); };
    ws.onclose = () => {
      $("ws").textContent = "reconnecting…"; $("ws").classList.remove("on");
      setTimeout(connect, 2000);
    };
    ws.onmessage = (ev) => {
      const msg = JSON.parse(ev.data);
      if (msg.type !== "events") return;
      for (const e of msg.events) {
        if (e.type !== "drone") continue;
        state.drones[e.sender_id] = Object.assign(state.drones[e.sender_id] || {}, e);
        if (e.lat_deg !== null && e.t_s !== null)
          addPoint(e.sender_id, { t_s: e.t_s, lat_deg: e.lat_deg, lon_deg: e.lon_deg,
                                  alt_m: e.alt_m });
      }
      render();
    };
  }

  function currentT() {
    if (state.tMax === null) return null;
    if ($("live").checked) { $("slider").value = 1000; return state.tMax; }
    const f = $("slider").value / 1000;
    return state.tMin + f * (state.tMax - state.tMin);
  }

  function niceStep(span) {
    const raw = span / 6, k = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 5, 10]) if (m * k >= raw) return m * k;
    return 10 * k;
  }
  function fmtM(v) { return v >= 1000 ? (v / 1000) + " km" : v + " m"; }

  function render() {
    const t = currentT();
    const W = canvas.width, H = canvas.height;
    ctx.clearRect(0, 0, W, H);
    // the view: every point within TAIL_S of t, and the receiver
    let xs = [0], ys = [0];
    const vis = {};
    for (const sid of Object.keys(state.tracks)) {
      const pts = state.tracks[sid].filter((p) => t === null || (p.t_s <= t && p.t_s >= t - TAIL_S));
      vis[sid] = pts.map((p) => enu(p.lat_deg, p.lon_deg));
      for (const q of vis[sid]) { xs.push(q[0]); ys.push(q[1]); }
    }
    const pad = 40;
    let x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
    let span = Math.max(x1 - x0, y1 - y0, 100) * 1.15;
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const s = Math.min(W - 2 * pad, H - 2 * pad) / span;
    const X = (e) => W / 2 + (e - cx) * s, Y = (n) => H / 2 - (n - cy) * s;
    // grid
    const step = niceStep(span);
    ctx.strokeStyle = "#e6eaf0"; ctx.lineWidth = 1; ctx.fillStyle = "#9aa3b2";
    ctx.font = "10px sans-serif";
    const eMin = cx - W / 2 / s, eMax = cx + W / 2 / s, nMin = cy - H / 2 / s, nMax = cy + H / 2 / s;
    for (let e = Math.ceil(eMin / step) * step; e <= eMax; e += step) {
      ctx.beginPath(); ctx.moveTo(X(e), 0); ctx.lineTo(X(e), H); ctx.stroke();
      ctx.fillText("E " + Math.round(e), X(e) + 2, H - 4);
    }
    for (let n = Math.ceil(nMin / step) * step; n <= nMax; n += step) {
      ctx.beginPath(); ctx.moveTo(0, Y(n)); ctx.lineTo(W, Y(n)); ctx.stroke();
      ctx.fillText("N " + Math.round(n), 2, Y(n) - 2);
    }
    // receiver
    ctx.fillStyle = "#1d2430";
    ctx.beginPath(); ctx.moveTo(X(0), Y(0) - 9); ctx.lineTo(X(0) - 7, Y(0) + 5);
    ctx.lineTo(X(0) + 7, Y(0) + 5); ctx.closePath(); ctx.fill();
    // tracks and positions
    for (const sid of Object.keys(vis)) {
      const pts = vis[sid], d = state.drones[sid] || {};
      if (!pts.length) continue;
      const c = COLOURS[trust(d)];
      ctx.strokeStyle = c; ctx.globalAlpha = 0.55; ctx.lineWidth = 2;
      ctx.beginPath();
      pts.forEach((q, i) => (i ? ctx.lineTo(X(q[0]), Y(q[1])) : ctx.moveTo(X(q[0]), Y(q[1]))));
      ctx.stroke(); ctx.globalAlpha = 1;
      const q = pts[pts.length - 1];
      ctx.fillStyle = c; ctx.beginPath(); ctx.arc(X(q[0]), Y(q[1]), 6, 0, 2 * Math.PI); ctx.fill();
      ctx.fillStyle = "#1d2430"; ctx.font = "11px sans-serif";
      ctx.fillText(d.uas_id || sid, X(q[0]) + 8, Y(q[1]) - 6);
    }
    // scale bar
    const bar = niceStep(span / 2);
    ctx.fillStyle = "#1d2430"; ctx.fillRect(pad, H - 26, bar * s, 4);
    ctx.font = "11px sans-serif"; ctx.fillText(fmtM(bar), pad, H - 30);
    ctx.fillText("ENU about the receiver · grid " + fmtM(step), W - 230, 16);
    $("tlabel").textContent = t === null ? "" : new Date(t * 1000).toISOString().slice(11, 21) + " UTC";
    renderList();
  }

  function renderList() {
    const rows = Object.values(state.drones).sort((a, b) => a.sender_id < b.sender_id ? -1 : 1);
    $("count").textContent = "(" + rows.length + ")";
    const body = document.querySelector("#senders tbody");
    body.innerHTML = rows.map((d) => {
      const tr = trust(d), f = d.flags || {};
      const reasons = Object.keys(f).map((k) => "<div><b>" + esc(k) + "</b> ×" +
        esc(f[k].count) + ": " + esc(f[k].reason) + "</div>").join("");
      const rep = d.reputation === null || d.reputation === undefined ? "–" :
        Number(d.reputation).toFixed(2);
      return "<tr class='" + (tr === "bad" ? "bad flagged" : tr === "warn" ? "flagged" : "ok") +
        "' data-sender='" + esc(d.sender_id) + "'><td><i class='dot " + tr + "'></i></td><td class='mono'>" +
        esc(d.sender_id) + "</td><td>" + esc(d.uas_id) + "</td><td>" + rep + "</td><td>" +
        esc(d.messages) + "</td><td class='flags'>" + (reasons || "<span class='muted'>none</span>") +
        "</td></tr>";
    }).join("");
  }

  $("slider").addEventListener("input", () => { $("live").checked = false; render(); });
  $("live").addEventListener("change", render);
  setInterval(refreshStats, 3000);
  load().catch((e) => { $("health").textContent = String(e); });
})();
