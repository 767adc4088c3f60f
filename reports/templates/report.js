/* asreplay report: draws the plots from the JSON embedded in the page (uPlot, inlined). */
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("asreplay-data").textContent);
  const groups = {};        // group name -> [uPlot]
  let syncing = false;
  window.asreplayPlots = [];
  // x axis of the trace plots: "t" time [s] or "d" distance driven [m] (spec.xd)
  let xmode = "t";
  // the two cursors, as session times [s] (null: not placed); shown in every time plot
  const cursors = { A: null, B: null };
  const CURSOR_STYLE = { A: ["#1d2330", []], B: ["#7a3cff", [6, 4]] };

  function xOf(spec) { return xmode === "d" && spec.xd ? spec.xd : spec.x; }
  function turnKeys() { return xmode === "d" ? ["s0", "s1", "sa"] : ["t0", "t1", "ta"]; }

  // index of the sample of the non-decreasing array a nearest to v
  function nearest(a, v) {
    let lo = 0, hi = a.length - 1;
    while (hi - lo > 1) { const mid = (lo + hi) >> 1; if (a[mid] <= v) lo = mid; else hi = mid; }
    return Math.abs(a[hi] - v) < Math.abs(a[lo] - v) ? hi : lo;
  }

  function turnShade(u) {
    if (!D.turns || !D.turns.length) return;
    const ctx = u.ctx, top = u.bbox.top, h = u.bbox.height;
    const [k0, k1] = turnKeys();
    ctx.save();
    for (const tr of D.turns) {
      if (tr[k0] === null || tr[k0] === undefined) continue;
      const x0 = u.valToPos(tr[k0], "x", true), x1 = u.valToPos(tr[k1], "x", true);
      if (x1 < u.bbox.left || x0 > u.bbox.left + u.bbox.width) continue;
      ctx.fillStyle = tr.dir === "left" ? "rgba(0,114,178,0.09)" : "rgba(213,94,0,0.09)";
      ctx.fillRect(x0, top, Math.max(x1 - x0, 1), h);
    }
    ctx.restore();
  }

  function turnLabels(u) {
    if (!D.turns || !D.turns.length) return;
    const ctx = u.ctx;
    ctx.save();
    ctx.font = Math.round(11 * devicePixelRatio) + "px system-ui, sans-serif";
    ctx.fillStyle = "#5d6675";
    ctx.textAlign = "center";
    const left = u.bbox.left, right = left + u.bbox.width;
    const ka = turnKeys()[2];
    for (const tr of D.turns) {
      if (tr[ka] === null || tr[ka] === undefined) continue;
      const x = u.valToPos(tr[ka], "x", true);
      if (x < left || x > right) continue;
      ctx.fillText(tr.id, x, u.bbox.top + 13 * devicePixelRatio);
    }
    ctx.restore();
  }

  function drawCursors(u) {
    const spec = u.asreplaySpec, ctx = u.ctx, top = u.bbox.top, h = u.bbox.height;
    const xs = xOf(spec);
    ctx.save();
    ctx.font = Math.round(11 * devicePixelRatio) + "px system-ui, sans-serif";
    for (const name of ["A", "B"]) {
      if (cursors[name] === null) continue;
      const x = u.valToPos(xs[nearest(spec.x, cursors[name])], "x", true);
      if (x < u.bbox.left || x > u.bbox.left + u.bbox.width) continue;
      ctx.strokeStyle = ctx.fillStyle = CURSOR_STYLE[name][0];
      ctx.setLineDash(CURSOR_STYLE[name][1].map(v => v * devicePixelRatio));
      ctx.lineWidth = 1.5 * devicePixelRatio;
      ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + h); ctx.stroke();
      ctx.fillText(name, x + 4 * devicePixelRatio, top + 26 * devicePixelRatio);
    }
    ctx.restore();
  }

  function fmt(v, digits) {
    return v === null || v === undefined || !isFinite(v) ? "–" : v.toFixed(digits);
  }

  // the readings at both cursors and B − A: time, distance, then every trace of every plot
  function updateReadout() {
    const el = document.getElementById("cursor-readout");
    if (!el) return;
    const plots = groups.time || [];
    if (!plots.length || (cursors.A === null && cursors.B === null)) {
      el.innerHTML = '<p class="note">Click a plot for cursor A, shift-click for cursor B.</p>';
      return;
    }
    const rows = [];
    function row(label, a, b, digits, cls) {
      const d = a !== null && b !== null && isFinite(a) && isFinite(b) ? b - a : null;
      rows.push("<tr" + (cls ? ' class="' + cls + '"' : "") + '><td class="l">' + label + "</td><td>" +
        fmt(a, digits) + "</td><td>" + fmt(b, digits) + "</td><td>" + fmt(d, digits) + "</td></tr>");
    }
    const first = plots[0].asreplaySpec;
    const idx = n => (cursors[n] === null ? null : nearest(first.x, cursors[n]));
    const ia = idx("A"), ib = idx("B");
    const pick = (arr, i) => (i === null || !arr ? null : arr[i]);
    row("time [s]", pick(first.x, ia), pick(first.x, ib), 3, "axis");
    if (first.xd) row("distance driven [m]", pick(first.xd, ia), pick(first.xd, ib), 1, "axis");
    for (const u of plots) {
      const spec = u.asreplaySpec;
      rows.push('<tr class="group"><td class="l" colspan="4">' + spec.title + "</td></tr>");
      const ja = cursors.A === null ? null : nearest(spec.x, cursors.A);
      const jb = cursors.B === null ? null : nearest(spec.x, cursors.B);
      const digits = spec.ylabel === "bar" ? 3 : 2;
      for (const s of spec.series) {
        row(s.label + " [" + spec.ylabel + "]", pick(s.y, ja), pick(s.y, jb), digits);
      }
    }
    el.innerHTML = '<table class="rt" id="cursor-table"><thead><tr><th class="l">at the cursors</th>' +
      "<th>A</th><th>B</th><th>B − A</th></tr></thead><tbody>" + rows.join("") + "</tbody></table>";
  }

  function setCursor(name, t) {
    cursors[name] = t;
    for (const u of groups.time || []) u.redraw(false, false);
    updateReadout();
  }
  window.asreplayCursor = setCursor;

  function wireCursorClicks(u) {
    let downX = null;
    u.over.addEventListener("mousedown", e => { downX = e.clientX; });
    u.over.addEventListener("click", e => {
      if (downX !== null && Math.abs(e.clientX - downX) > 3) return;  // a drag: a zoom
      const spec = u.asreplaySpec;
      const i = nearest(xOf(spec), u.posToVal(u.cursor.left, "x"));
      setCursor(e.shiftKey ? "B" : "A", spec.x[i]);
    });
  }

  function syncX(u, key) {
    if (key !== "x" || syncing) return;
    syncing = true;
    const min = u.scales.x.min, max = u.scales.x.max;
    for (const p of groups[u.asreplayGroup] || []) {
      if (p !== u) p.setScale("x", { min: min, max: max });
    }
    syncing = false;
  }

  function plotWidth(el) {
    return Math.max(320, Math.floor(el.clientWidth || el.parentNode.clientWidth || 900));
  }

  function xLabel(spec) {
    if (spec.group === "time" && xmode === "d" && spec.xd) return "distance driven [m]";
    return spec.xlabel || "t [s]";
  }

  function makePlot(spec, el) {
    const series = [{ label: xLabel(spec) }];
    const data = [spec.group === "time" ? xOf(spec) : spec.x];
    for (const s of spec.series) {
      series.push({
        label: s.label, stroke: s.color, width: s.width || 1.25,
        dash: s.dash || undefined, spanGaps: !!s.points,
        points: s.points ? { show: true, size: 7, fill: s.color } : { show: false },
      });
      data.push(s.y);
    }
    const hooks = { setScale: [syncX] };
    if (spec.shade) { hooks.drawClear = [turnShade]; hooks.draw = [turnLabels]; }
    if (spec.group === "time") (hooks.draw = hooks.draw || []).push(drawCursors);
    const opts = {
      title: spec.title, width: plotWidth(el), height: spec.height || 280,
      cursor: { sync: { key: "asreplay-" + spec.group }, drag: { x: true, y: false } },
      scales: { x: spec.logx ? { time: false, distr: 3 } : { time: false } },
      series: series,
      axes: [{ label: xLabel(spec) }, { label: spec.ylabel, size: 64 }],
      hooks: hooks,
    };
    if (spec.categories) {  // x is an index into labels (nights)
      const cats = spec.categories;
      opts.scales.x.range = function () { return [-0.4, Math.max(cats.length - 0.6, 0.4)]; };
      opts.axes[0].incrs = [1];
      opts.axes[0].values = function (u, splits) {
        return splits.map(v => (Number.isInteger(v) && cats[v] !== undefined ? cats[v] : ""));
      };
    }
    const u = new uPlot(opts, data, el);
    u.asreplayGroup = spec.group;
    u.asreplaySpec = spec;
    u.asreplayEl = el;
    if (spec.group === "time") wireCursorClicks(u);
    (groups[spec.group] = groups[spec.group] || []).push(u);
    window.asreplayPlots.push(u);
    return u;
  }

  function drawMap(canvas, m) {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth || 800, h = canvas.clientHeight || 380;
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    const ctx = canvas.getContext("2d");
    ctx.scale(dpr, dpr);
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (let i = 0; i < m.x.length; i++) {
      x0 = Math.min(x0, m.x[i]); x1 = Math.max(x1, m.x[i]);
      y0 = Math.min(y0, m.y[i]); y1 = Math.max(y1, m.y[i]);
    }
    const pad = 24, sx = (w - 2 * pad) / Math.max(x1 - x0, 1e-9), sy = (h - 2 * pad) / Math.max(y1 - y0, 1e-9);
    const s = Math.min(sx, sy);
    const ox = (w - s * (x1 - x0)) / 2, oy = (h - s * (y1 - y0)) / 2;
    const X = v => ox + s * (v - x0), Y = v => h - (oy + s * (v - y0));
    ctx.lineWidth = 3; ctx.strokeStyle = "#c3c8d0"; ctx.lineJoin = "round";
    ctx.beginPath();
    for (let i = 0; i < m.x.length; i++) { i ? ctx.lineTo(X(m.x[i]), Y(m.y[i])) : ctx.moveTo(X(m.x[i]), Y(m.y[i])); }
    ctx.stroke();
    ctx.font = "12px system-ui, sans-serif"; ctx.textAlign = "center";
    for (const tr of m.turns) {
      ctx.strokeStyle = tr.dir === "left" ? "#0072b2" : "#d55e00";
      ctx.lineWidth = 4; ctx.beginPath();
      for (let i = 0; i < tr.x.length; i++) { i ? ctx.lineTo(X(tr.x[i]), Y(tr.y[i])) : ctx.moveTo(X(tr.x[i]), Y(tr.y[i])); }
      ctx.stroke();
      ctx.fillStyle = "#1d2330";
      ctx.fillText(tr.id, X(tr.ax) + 12, Y(tr.ay) - 8);
    }
    ctx.fillStyle = "#1d2330"; ctx.beginPath();
    ctx.arc(X(m.x[0]), Y(m.y[0]), 5, 0, 2 * Math.PI); ctx.fill();
    ctx.fillText("start", X(m.x[0]), Y(m.y[0]) + 18);
  }

  // headroom over the track (green: full range left, red: none) with the conflict rings
  function drawHeadroomMap(canvas, m, sid) {
    const dpr = window.devicePixelRatio || 1;
    const w = canvas.clientWidth || 800, h = canvas.clientHeight || 380;
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    const ctx = canvas.getContext("2d");
    ctx.scale(dpr, dpr);
    ctx.clearRect(0, 0, w, h);
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (let i = 0; i < m.x.length; i++) {
      x0 = Math.min(x0, m.x[i]); x1 = Math.max(x1, m.x[i]);
      y0 = Math.min(y0, m.y[i]); y1 = Math.max(y1, m.y[i]);
    }
    const pad = 24, s = Math.min((w - 2 * pad) / Math.max(x1 - x0, 1e-9), (h - 2 * pad) / Math.max(y1 - y0, 1e-9));
    const ox = (w - s * (x1 - x0)) / 2, oy = (h - s * (y1 - y0)) / 2;
    const X = v => ox + s * (v - x0), Y = v => h - (oy + s * (v - y0));
    const d = m.schemes[sid];
    if (!d) return;
    ctx.lineWidth = 5; ctx.lineCap = "round";
    for (let i = 1; i < m.x.length; i++) {
      const frac = Math.max(0, Math.min(1, (d.headroom_kpa[i] === null ? 1 : d.headroom_kpa[i] / m.ceiling_kpa)));
      ctx.strokeStyle = "hsl(" + Math.round(120 * frac) + ",75%,42%)";
      ctx.beginPath(); ctx.moveTo(X(m.x[i - 1]), Y(m.y[i - 1])); ctx.lineTo(X(m.x[i]), Y(m.y[i])); ctx.stroke();
    }
    ctx.strokeStyle = "#111"; ctx.lineWidth = 2;
    for (const c of d.conflicts) {
      ctx.beginPath(); ctx.arc(X(c.x), Y(c.y), 5 + Math.min(12, 2 * c.peak_kpa), 0, 2 * Math.PI); ctx.stroke();
    }
    canvas.dataset.conflicts = String(d.conflicts.length);
    canvas.dataset.scheme = sid;
  }

  function seatChecksSetup() {
    const S = D.seat_checks;
    if (!S) return;
    for (const spec of S.plots || []) {
      const el = document.getElementById(spec.id);
      if (el) makePlot(spec, el);
    }
    const canvas = document.getElementById("headroom-map"), sel = document.getElementById("headroom-scheme");
    if (canvas && sel && S.map) {
      const draw = function () { drawHeadroomMap(canvas, S.map, sel.value); };
      sel.addEventListener("change", draw);
      window.addEventListener("resize", draw);
      draw();
    }
  }

  function zoomAll(group, min, max) {
    for (const p of groups[group] || []) p.setScale("x", { min: min, max: max });
  }

  // rebuild the trace plots on the other x axis: time [s] or distance driven [m]
  function setXMode(mode) {
    if (mode === xmode) return;
    xmode = mode;
    for (const u of (groups.time || []).slice()) {
      const spec = u.asreplaySpec, el = u.asreplayEl;
      u.destroy();
      groups.time = groups.time.filter(p => p !== u);
      window.asreplayPlots = window.asreplayPlots.filter(p => p !== u);
      el.innerHTML = "";
      makePlot(spec, el);
    }
    updateReadout();
  }
  window.asreplaySetXMode = setXMode;

  // a turn's span on the current x axis, from the row's times (distances looked up in D.turns)
  function span(t0, t1) {
    if (xmode !== "d") return [t0, t1];
    const tr = (D.turns || []).find(x => Math.abs(x.t0 - t0) < 1e-3 && x.s0 !== null);
    return tr ? [tr.s0, tr.s1] : [t0, t1];
  }

  function wireTurnRows() {
    for (const input of document.querySelectorAll('input[name="xmode"]')) {
      input.addEventListener("change", function () { if (input.checked) setXMode(input.value); });
    }
    const clear = document.getElementById("clear-cursors");
    if (clear) clear.addEventListener("click", function () { setCursor("A", null); setCursor("B", null); });
    for (const row of document.querySelectorAll("tr[data-t0]")) {
      row.addEventListener("click", function () {
        const [t0, t1] = span(parseFloat(row.dataset.t0), parseFloat(row.dataset.t1));
        const pad = Math.max(xmode === "d" ? 10 : 0.5, 0.25 * (t1 - t0));
        zoomAll("time", t0 - pad, t1 + pad);
        const first = (groups.time || [])[0];
        if (first) first.root.scrollIntoView({ behavior: "smooth", block: "start" });
      });
    }
    const reset = document.getElementById("reset-zoom");
    if (reset) reset.addEventListener("click", function () {
      const r = xmode === "d" && D.s_range ? D.s_range : D.t_range;
      zoomAll("time", r[0], r[1]);
    });
  }

  function compareSetup() {
    const C = D.compare;
    if (!C) return;
    const turnSel = document.getElementById("cmp-turn"), schemeSel = document.getElementById("cmp-scheme");
    const alignSel = document.getElementById("cmp-align");
    const els = [document.getElementById("cmp-perceived"), document.getElementById("cmp-total")];
    const kinds = [["perceived", "perceived lateral pressure [kPa]"], ["total", "physical lateral pressure [kPa]"]];
    const plots = [];
    function build() {
      const d = C.data[turnSel.value], sid = schemeSel.value;
      // by lap distance where the turn has it (every run with a lap distance), else by time
      const byDist = alignSel && alignSel.value === "distance" && d.xd;
      if (alignSel) alignSel.querySelector('option[value="distance"]').disabled = !d.xd;
      const x = byDist ? d.xd : d.x, ref = byDist ? d.ref_d : d.ref;
      const sch = byDist ? d.schemes_d : d.schemes;
      for (let k = 0; k < 2; k++) {
        const kind = kinds[k][0];
        const series = [];
        C.runs.forEach(function (label, r) {
          series.push({ label: "chassis reference (" + label + ")", color: "#e64b35", width: 2,
                        dash: r ? [6, 4] : undefined, y: ref[kind][r] });
        });
        C.runs.forEach(function (label, r) {
          series.push({ label: sid + " (" + label + ")", color: C.run_colors[r], width: 1.6,
                        dash: r ? [6, 4] : undefined, y: sch[sid] ? sch[sid][kind][r] : x.map(() => null) });
        });
        const spec = { title: d.label + " — " + kinds[k][1], ylabel: "kPa",
                       xlabel: byDist ? "lap distance [m]" : "time since turn entry [s]",
                       x: x, series: series, group: "aligned", shade: false, height: 260 };
        if (plots[k]) { plots[k].destroy(); groups.aligned = groups.aligned.filter(p => p !== plots[k]);
                        window.asreplayPlots = window.asreplayPlots.filter(p => p !== plots[k]); }
        els[k].innerHTML = "";
        plots[k] = makePlot(spec, els[k]);
      }
    }
    turnSel.addEventListener("change", build);
    schemeSel.addEventListener("change", build);
    if (alignSel) alignSel.addEventListener("change", build);
    build();
  }

  function render() {
    for (const spec of D.plots) {
      const el = document.getElementById(spec.id);
      if (el) makePlot(spec, el);
    }
    const mapEl = document.getElementById("track-map");
    if (mapEl && D.map) drawMap(mapEl, D.map);
    seatChecksSetup();
    wireTurnRows();
    compareSetup();
    window.addEventListener("resize", function () {
      for (const p of window.asreplayPlots) p.setSize({ width: plotWidth(p.root.parentNode), height: p.height });
      if (mapEl && D.map) drawMap(mapEl, D.map);
    });
    updateReadout();
    window.asreplayReady = true;
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", render);
  else render();
})();
