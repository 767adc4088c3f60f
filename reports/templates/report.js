/* asreplay report: draws the plots from the JSON embedded in the page (uPlot, inlined). */
(function () {
  "use strict";
  const D = JSON.parse(document.getElementById("asreplay-data").textContent);
  const groups = {};        // group name -> [uPlot]
  let syncing = false;
  window.asreplayPlots = [];

  function turnShade(u) {
    if (!D.turns || !D.turns.length) return;
    const ctx = u.ctx, top = u.bbox.top, h = u.bbox.height;
    ctx.save();
    for (const tr of D.turns) {
      const x0 = u.valToPos(tr.t0, "x", true), x1 = u.valToPos(tr.t1, "x", true);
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
    for (const tr of D.turns) {
      const x = u.valToPos(tr.ta, "x", true);
      if (x < left || x > right) continue;
      ctx.fillText(tr.id, x, u.bbox.top + 13 * devicePixelRatio);
    }
    ctx.restore();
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

  function makePlot(spec, el) {
    const series = [{ label: spec.xlabel || "t [s]" }];
    const data = [spec.x];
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
    const opts = {
      title: spec.title, width: plotWidth(el), height: spec.height || 280,
      cursor: { sync: { key: "asreplay-" + spec.group }, drag: { x: true, y: false } },
      scales: { x: { time: false } },
      series: series,
      axes: [{ label: spec.xlabel || "t [s]" }, { label: spec.ylabel, size: 64 }],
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

  function zoomAll(group, min, max) {
    for (const p of groups[group] || []) p.setScale("x", { min: min, max: max });
  }

  function wireTurnRows() {
    for (const row of document.querySelectorAll("tr[data-t0]")) {
      row.addEventListener("click", function () {
        const t0 = parseFloat(row.dataset.t0), t1 = parseFloat(row.dataset.t1);
        const pad = Math.max(0.5, 0.25 * (t1 - t0));
        zoomAll("time", t0 - pad, t1 + pad);
        const first = (groups.time || [])[0];
        if (first) first.root.scrollIntoView({ behavior: "smooth", block: "start" });
      });
    }
    const reset = document.getElementById("reset-zoom");
    if (reset) reset.addEventListener("click", function () {
      zoomAll("time", D.t_range[0], D.t_range[1]);
    });
  }

  function compareSetup() {
    const C = D.compare;
    if (!C) return;
    const turnSel = document.getElementById("cmp-turn"), schemeSel = document.getElementById("cmp-scheme");
    const els = [document.getElementById("cmp-perceived"), document.getElementById("cmp-total")];
    const kinds = [["perceived", "perceived lateral pressure [kPa]"], ["total", "physical lateral pressure [kPa]"]];
    const plots = [];
    function build() {
      const d = C.data[turnSel.value], sid = schemeSel.value;
      for (let k = 0; k < 2; k++) {
        const kind = kinds[k][0];
        const series = [];
        C.runs.forEach(function (label, r) {
          series.push({ label: "chassis reference (" + label + ")", color: "#e64b35", width: 2,
                        dash: r ? [6, 4] : undefined, y: d.ref[kind][r] });
        });
        C.runs.forEach(function (label, r) {
          series.push({ label: sid + " (" + label + ")", color: C.run_colors[r], width: 1.6,
                        dash: r ? [6, 4] : undefined, y: d.schemes[sid] ? d.schemes[sid][kind][r] : d.x.map(() => null) });
        });
        const spec = { title: d.label + " — " + kinds[k][1], ylabel: "kPa", xlabel: "time since turn entry [s]",
                       x: d.x, series: series, group: "aligned", shade: false, height: 260 };
        if (plots[k]) { plots[k].destroy(); groups.aligned = groups.aligned.filter(p => p !== plots[k]);
                        window.asreplayPlots = window.asreplayPlots.filter(p => p !== plots[k]); }
        els[k].innerHTML = "";
        plots[k] = makePlot(spec, els[k]);
      }
    }
    turnSel.addEventListener("change", build);
    schemeSel.addEventListener("change", build);
    build();
  }

  function render() {
    for (const spec of D.plots) {
      const el = document.getElementById(spec.id);
      if (el) makePlot(spec, el);
    }
    const mapEl = document.getElementById("track-map");
    if (mapEl && D.map) drawMap(mapEl, D.map);
    wireTurnRows();
    compareSetup();
    window.addEventListener("resize", function () {
      for (const p of window.asreplayPlots) p.setSize({ width: plotWidth(p.root.parentNode), height: p.height });
      if (mapEl && D.map) drawMap(mapEl, D.map);
    });
    window.asreplayReady = true;
  }

  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", render);
  else render();
})();
