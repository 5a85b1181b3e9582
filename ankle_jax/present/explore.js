// The exploration page's glue between its Bokeh views: brushes, pickers, colours, curves, export.
// State: brushes (quantity -> [lo, hi]), picks (rows clicked). A design is selected when it lies
// inside every brush; every view redraws from that one mask.
(function () {
  "use strict";
  const META = JSON.parse(document.getElementById("explore-data").textContent);
  const E = (window.explore = { ready: false, brushes: {}, picks: [], meta: META, times: { script: performance.now() } });
  const GREY = "#cfcfcf";
  let doc, M = {}, D, N, pcAxes = [], pcNorm = {}, mask, nd = new Set(META.nondominated);

  function model(name) { return doc.get_model_by_name(name); }
  // labels are a catalog's words (a user's MGDB folder may hold any): text, never markup
  const esc = (t) => String(t).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
  function fmt(v) {
    if (typeof v === "string") return v;
    if (v === null || v === undefined || Number.isNaN(v)) return "";
    if (!Number.isFinite(v)) return v > 0 ? "inf" : "-inf";
    return Number(v.toPrecision(5)).toString();
  }
  function label(n) { const q = META.quantities[n]; return q.unit ? `${q.label} [${q.unit}]` : q.label; }
  function isLabel(n) { return META.labels.includes(n); }

  // --- parallel-coordinate scales: per axis, value -> [0, 1] (log where a positive axis spans 2 decades)
  function scaleOf(n) {
    const v = D[n];
    if (isLabel(n)) {
      const cats = [...new Set(v)].sort();
      const pos = new Map(cats.map((c, i) => [c, cats.length > 1 ? i / (cats.length - 1) : 0.5]));
      return { cats, f: (x) => pos.get(x), ticks: cats.map((c) => [pos.get(c), c]) };
    }
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < N; i++) { const x = v[i]; if (Number.isFinite(x)) { if (x < lo) lo = x; if (x > hi) hi = x; } }
    if (!(hi >= lo)) { lo = 0; hi = 1; }
    const log = lo > 0 && hi / lo > 100;
    const a = log ? Math.log10(lo) : lo, b = log ? Math.log10(hi) : hi, w = b > a ? b - a : 1;
    const f = (x) => (Number.isFinite(x) ? ((log ? Math.log10(x) : x) - a) / w : x > 0 ? 1.06 : NaN);
    const inv = (y) => { const z = a + y * w; return log ? Math.pow(10, z) : z; };
    return { f, inv, lo, hi, log };
  }

  function inBrushes(i) {
    for (const n in E.brushes) {
      const [lo, hi] = E.brushes[n], x = D[n][i];
      if (isLabel(n)) { if (!(pcNorm[n].f(x) >= lo && pcNorm[n].f(x) <= hi)) return false; }
      else if (!(x >= lo && x <= hi)) return false;
    }
    return true;
  }

  function pcLine(rows) {
    const k = pcAxes.length, xs = new Float64Array(rows.length * (k + 1)), ys = new Float64Array(rows.length * (k + 1));
    let j = 0;
    for (const i of rows) {
      for (let a = 0; a < k; a++) { xs[j] = a; ys[j] = pcNorm[pcAxes[a]].f(D[pcAxes[a]][i]); j++; }
      xs[j] = NaN; ys[j] = NaN; j++;
    }
    return { x: xs, y: ys };
  }

  function frontRows(xn, yn) {
    // the non-dominated rows of the drawn points on (xn, yn): exact over the file for the table's front
    if (xn === META.front[0] && yn === META.front[1]) return [...nd];
    const sx = META.quantities[xn].sense === "max" ? -1 : 1, sy = META.quantities[yn].sense === "max" ? -1 : 1;
    const rows = [];
    for (let i = 0; i < N; i++) if (Number.isFinite(D[xn][i]) && Number.isFinite(D[yn][i])) rows.push(i);
    rows.sort((p, q) => sx * (D[xn][p] - D[xn][q]) || sy * (D[yn][p] - D[yn][q]));
    const out = []; let best = Infinity;
    for (const i of rows) { const y = sy * D[yn][i]; if (y < best) { out.push(i); best = y; } }
    return out;
  }

  function colours() {
    const n = document.getElementById("pick-colour").value, v = D[n], out = new Array(N);
    const legend = document.getElementById("colour-legend");
    if (isLabel(n)) {
      const cats = [...new Set(v)].sort(), pal = META.palette;
      const idx = new Map(cats.map((c, i) => [c, pal[i % pal.length]]));
      for (let i = 0; i < N; i++) out[i] = idx.get(v[i]);
      legend.innerHTML = `colour: ${label(n)}: ` + cats.slice(0, 20).map((c) =>
        `<span class="sw" style="background:${idx.get(c)}"></span>${esc(c)}`).join("") + (cats.length > 20 ? " …" : "");
    } else {
      const s = scaleOf(n), pal = META.viridis;
      for (let i = 0; i < N; i++) {
        const t = s.f(v[i]);
        out[i] = Number.isFinite(t) ? pal[Math.max(0, Math.min(255, Math.round(t * 255)))] : GREY;
      }
      legend.innerHTML = `colour: ${label(n)}, from ${fmt(s.lo)} <span class="sw" style="background:${pal[0]}"></span>` +
        `to ${fmt(s.hi)} <span class="sw" style="background:${pal[255]}"></span>${s.log ? " (log scale)" : ""}`;
    }
    return out;
  }

  let baseColour = null;
  E.update = function () {
    mask = new Uint8Array(N);
    const sel = [];
    for (let i = 0; i < N; i++) if (inBrushes(i)) { mask[i] = 1; sel.push(i); }
    const col = new Array(N), alpha = new Float64Array(N);
    for (let i = 0; i < N; i++) { col[i] = mask[i] ? baseColour[i] : GREY; alpha[i] = mask[i] ? 0.75 : 0.25; }
    const d = M.points.data;
    M.points.data = { ...d, _color: col, _alpha: alpha };
    M.pc_sel.data = pcLine(sel);
    const count = document.getElementById("count");
    count.dataset.selected = String(sel.length);
    count.textContent = `${sel.length} of ${N} designs selected`;
    M.front.title.text = `Front: ${sel.length} of ${N} drawn designs selected`;
    M.pc.title.text = `Parallel coordinates: ${sel.length} selected (brushes: ${Object.keys(E.brushes).join(", ") || "none"})`;
    // table: the selected designs, picks first
    const rows = [...new Set([...E.picks, ...sel])].slice(0, 1000), t = {};
    for (const c of META.table_columns) t[c] = rows.map((i) => D[c][i]);
    M.table.data = t;
    document.getElementById("table-title").textContent =
      `Selected designs: ${sel.length}${sel.length > 1000 ? " (first 1000 listed)" : ""}; picked: ${E.picks.length}.`;
    E.selected = sel;
    drawBrushes();
  };

  function drawBrushes() {
    const pb = { l: [], r: [], b: [], t: [] };
    pcAxes.forEach((n, a) => {
      if (!(n in E.brushes)) return;
      const [lo, hi] = E.brushes[n], s = pcNorm[n];
      pb.l.push(a - 0.12); pb.r.push(a + 0.12);
      pb.b.push(isLabel(n) ? lo : s.f(lo)); pb.t.push(isLabel(n) ? hi : s.f(hi));
    });
    M.pc_brush.data = pb;
    const xn = E.x, yn = E.y, fb = { l: [], r: [], b: [], t: [] };
    if (xn in E.brushes || yn in E.brushes) {
      const span = (n) => [pcNorm[n].lo, pcNorm[n].hi];  // an unbrushed side spans the drawn values
      const clip = (n, [lo, hi]) => [Math.max(lo, pcNorm[n].lo), Math.min(hi, pcNorm[n].hi)];
      const [l, r] = clip(xn, E.brushes[xn] || span(xn)), [b, t] = clip(yn, E.brushes[yn] || span(yn));
      fb.l.push(l); fb.r.push(r); fb.b.push(b); fb.t.push(t);
    }
    M.front_brush.data = fb;
  }

  E.setXY = function (xn, yn) {
    E.x = xn; E.y = yn;
    const d = M.points.data;
    M.points.data = { ...d, _x: Float64Array.from(D[xn]), _y: Float64Array.from(D[yn]) };
    const f = frontRows(xn, yn);
    M.nd.data = { x: f.map((i) => D[xn][i]), y: f.map((i) => D[yn][i]) };
    const r = META.recommended;
    M.rec.data = r === null ? { x: [], y: [] } : { x: [D[xn][r]], y: [D[yn][r]] };
    M.front.below[0].axis_label = label(xn);
    M.front.left[0].axis_label = label(yn);
    E.frontRows = f;
    showPicks();
    drawBrushes();
  };

  function showPicks() {
    const p = E.picks;
    M.picked.data = { x: p.map((i) => D[E.x][i]), y: p.map((i) => D[E.y][i]) };
    M.pc_pick.data = pcLine(p);
  }

  // a design axis by the registry's symbol and unit: "θ_eq = -5°", "k_p = 200 N·m/rad", "n = 111.6"
  function axisText(n, v) {
    const q = META.quantities[n] || {}, sym = q.symbol || n;
    if (n === "k_s" && !isFinite(v)) return `${sym} = rigid`;
    return `${sym} = ${fmt(v)}${q.unit === "°" ? "°" : q.unit ? " " + q.unit : ""}`;
  }

  function describe(i) {
    const parts = [`id ${D._id[i]}`];
    for (const n of META.labels.slice(0, 1)) parts.push(D[n][i]);
    if (META.labels.includes("drive_name")) parts.push(D.drive_name[i]);  // a catalog drive in words
    for (const n of META.axes) parts.push(axisText(n, D[n][i]));
    return parts.join(", ");
  }

  E.command = function (i) {
    return [META.prefix, META.commands[i], META.suffix].filter((w) => w).join(" ");
  };

  // a click picks the drawn point nearest to it on screen (within 10 px; ties: one with curves); shift adds
  E.onTap = function (ev) {
    const v = Bokeh.index.find_one(M.front), xs = v.frame.x_scale, ys = v.frame.y_scale;
    let best = -1, bd = 100;
    for (let i = 0; i < N; i++) {
      const dx = xs.compute(D[E.x][i]) - ev.sx, dy = ys.compute(D[E.y][i]) - ev.sy, d = dx * dx + dy * dy;
      if (d < bd || (d === bd && best >= 0 && String(i) in META.curves && !(String(best) in META.curves))) {
        bd = d; best = i;
      }
    }
    M.points.selected.indices = [];
    if (best < 0) return;
    const shift = ev.modifiers && ev.modifiers.shift;
    E.onPick(shift ? [...E.picks.filter((i) => i !== best), best] : [best]);
  };

  E.onPick = function (indices) {
    E.picks = [...indices];
    showPicks();
    E.showCurves(E.picks.length ? E.picks[E.picks.length - 1] : null);
    E.update();
  };

  E.showCurves = function (i) {
    const title = document.getElementById("curve-title");
    const empty = { xs: [], ys: [], color: [], label: [] };
    const names = ["curve_T", "curve_T_s", "curve_I", "curve_U", "curve_P", "limit_current", "limit_voltage"];
    if (i === null) { for (const n of names) M[n].data = empty; title.dataset.row = ""; return; }
    const c = META.curves[String(i)];
    title.dataset.row = String(i);
    if (!c) {
      for (const n of names) M[n].data = empty;
      title.dataset.curves = "0";
      title.textContent = `${describe(i)}: no curves stored (only for the non-dominated designs, the recommendation ` +
        `and --include). Re-evaluate it: ${E.command(i)}`;
      return;
    }
    const k = c.conditions.length, pal = META.palette;
    const colour = (j) => (k === 1 ? "#1f77b4" : pal[j % pal.length]);
    const lines = (key) => ({ xs: c.percent, ys: c[key], color: c.conditions.map((_, j) => colour(j)),
                              label: c.conditions });
    M.curve_T.data = lines("T");
    M.curve_T_s.data = lines("T_s");
    M.curve_I.data = lines("I");
    M.curve_U.data = lines("U");
    M.curve_P.data = lines("P");
    const lim = (v) => (v === null ? empty : { xs: [[0, 100], [0, 100]], ys: [[v, v], [-v, -v]],
                                              color: ["#d62728", "#d62728"], label: ["limit", "limit"] });
    M.limit_current.data = lim(c.I_max);
    M.limit_voltage.data = lim(c.U_max);
    const peak = (a) => Math.max(...a);
    const cond = k > 1 ? " Conditions: " + c.conditions.map((n, j) =>
      `<span style="color:${colour(j)}">■</span> ${esc(n)}`).join(" ") : "";
    title.dataset.curves = "1";
    title.innerHTML = `<b>${esc(describe(i))}</b>. Solid: joint torque T, dashed: springs' share T<sub>s</sub>; ` +
      `peak |I| ${fmt(peak(c.peak_I))} A of ${fmt(c.I_max)} A, peak |U| ${fmt(peak(c.peak_U))} V of ` +
      `${fmt(c.U_max)} V (dotted: limits), peak |P| ${fmt(peak(c.peak_P))} W.${cond}`;
  };

  E.onBox = function (where, ev) {
    const g = ev.geometry;
    if (!ev.final || g.type !== "rect") return;  // a tap's point geometry is a pick, not a brush
    if (where === "front") {
      E.brushes[E.x] = [Math.min(g.x0, g.x1), Math.max(g.x0, g.x1)];
      E.brushes[E.y] = [Math.min(g.y0, g.y1), Math.max(g.y0, g.y1)];
    } else {
      const a = Math.round(E.panX === undefined ? (g.x0 + g.x1) / 2 : E.panX);
      if (a < 0 || a >= pcAxes.length) return;
      const n = pcAxes[a], lo = Math.max(0, Math.min(g.y0, g.y1)), hi = Math.min(1.06, Math.max(g.y0, g.y1));
      // a label axis brushes its positions; a numeric one its values (the top end takes inf: rigid springs)
      E.brushes[n] = isLabel(n) ? [lo, hi] : [pcNorm[n].inv(lo), hi >= 1.05 ? Infinity : pcNorm[n].inv(hi)];
    }
    E.update();
  };

  E.onPanStart = function (where, ev) { E.panX = ev.x; };

  E.onDoubleTap = function (where, ev) {
    const a = Math.round(ev.x);
    if (a >= 0 && a < pcAxes.length) { delete E.brushes[pcAxes[a]]; E.update(); }
  };

  E.clearBrushes = function () { E.brushes = {}; E.update(); };

  // --- export: the picked designs and, where a brush is set, every selected one
  E.exportRows = function () {
    const brushed = Object.keys(E.brushes).length > 0;
    let rows = [...E.picks];
    if (brushed) rows = [...new Set([...rows, ...E.selected])];
    if (!rows.length) rows = [...E.selected];
    const cols = [...META.labels, ...META.axes, ...META.metrics];
    return rows.map((i) => {
      const o = { id: D._id[i], picked: E.picks.includes(i), nondominated: nd.has(i),
                  recommended: i === META.recommended };
      for (const c of cols) { const v = D[c][i]; o[c] = typeof v === "number" && !Number.isFinite(v) ? fmt(v) : v; }
      o.command = E.command(i);
      return o;
    });
  };
  E.csv = function () {
    const rows = E.exportRows();
    if (!rows.length) return "";
    const keys = Object.keys(rows[0]);
    const q = (v) => { const s = String(v); return /[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s; };
    return [keys.join(","), ...rows.map((r) => keys.map((k) => q(r[k])).join(","))].join("\n") + "\n";
  };
  E.json = function () {
    return JSON.stringify({ file: META.path, kind: META.kind, front: META.front, brushes: E.brushes,
                            units: Object.fromEntries(Object.entries(META.quantities).map(([k, v]) => [k, v.unit])),
                            designs: E.exportRows() }, null, 1);
  };
  function download(text, name, type) {
    const a = document.createElement("a");
    a.href = URL.createObjectURL(new Blob([text], { type }));
    a.download = name;
    document.body.appendChild(a);
    a.click();
    setTimeout(() => { URL.revokeObjectURL(a.href); a.remove(); }, 1000);
  }

  // --- page coordinates of a data point of a plot (for tests and tours)
  E.toPage = function (plotName, x, y) {
    const v = Bokeh.index.find_one(model(plotName));
    const r = v.canvas_view.el.getBoundingClientRect();
    return { x: r.left + v.frame.x_scale.compute(x), y: r.top + v.frame.y_scale.compute(y) };
  };
  E.pcAxes = () => pcAxes.slice();

  function bytes(b64) {
    const s = atob(b64), out = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
    return out.buffer;
  }
  function decode(cols) {
    const out = {};
    for (const [n, c] of Object.entries(cols)) {
      if (c.cats) { const codes = new Float32Array(bytes(c.codes)); out[n] = Array.from(codes, (k) => c.cats[k]); }
      else out[n] = c.dtype === "f8" ? new Float64Array(bytes(c.b64)) : Float64Array.from(new Float32Array(bytes(c.b64)));
    }
    return out;
  }

  function init() {
    E.times.views = performance.now();
    for (const n of ["points", "nd", "picked", "rec", "front_brush", "pc_all", "pc_sel", "pc_nd", "pc_pick", "pc_rec",
                     "pc_axes", "pc_brush", "pc_labels", "table", "front", "pc", "curve_T", "curve_T_s", "curve_I",
                     "curve_U", "curve_P", "limit_current", "limit_voltage"]) M[n] = model(n);
    D = decode(META.columns);
    N = D._id.length;
    D._x = Float64Array.from(D[META.front[0]]); D._y = Float64Array.from(D[META.front[1]]);
    D._color = new Array(N).fill("#1f77b4"); D._alpha = new Float64Array(N).fill(0.6);
    M.points.data = D;
    pcAxes = [...META.labels.filter((n) => n === "motor"), ...META.axes, ...META.metrics];
    for (const n of pcAxes) pcNorm[n] = scaleOf(n);
    const k = pcAxes.length;
    M.pc.x_range.start = -0.6; M.pc.x_range.end = k - 0.1;  // room for the last axis's label
    M.pc_axes.data = { x0: pcAxes.map((_, a) => a), x1: pcAxes.map((_, a) => a), y0: pcAxes.map(() => 0),
                       y1: pcAxes.map(() => 1) };
    const lab = { x: [], y: [], text: [] };
    pcAxes.forEach((n, a) => {
      const s = pcNorm[n], q = META.quantities[n];
      lab.x.push(a); lab.y.push(a % 2 ? 1.09 : 1.14); lab.text.push(q ? q.compact : n);  // the registry's few words and unit
      if (s.cats) for (const [p, c] of s.ticks.slice(0, 12)) { lab.x.push(a + 0.02); lab.y.push(p); lab.text.push(c); }
      else { lab.x.push(a); lab.y.push(-0.05); lab.text.push(fmt(s.lo)); lab.x.push(a); lab.y.push(1.04); lab.text.push(fmt(s.hi)); }
    });
    M.pc_labels.data = lab;
    M.pc_all.data = pcLine([...Array(N).keys()]);
    M.pc_nd.data = pcLine(META.nondominated);
    M.pc_rec.data = pcLine(META.recommended === null ? [] : [META.recommended]);
    const px = document.getElementById("pick-x"), py = document.getElementById("pick-y");
    const pcol = document.getElementById("pick-colour");
    px.value = META.front[0]; py.value = META.front[1];
    pcol.value = META.colour;
    px.onchange = py.onchange = () => E.setXY(px.value, py.value);
    pcol.onchange = () => { baseColour = colours(); E.update(); };
    document.getElementById("clear-brushes").onclick = E.clearBrushes;
    document.getElementById("export-csv").onclick = () => download(E.csv(), "explore_selection.csv", "text/csv");
    document.getElementById("export-json").onclick = () => download(E.json(), "explore_selection.json", "application/json");
    baseColour = colours();
    E.setXY(META.front[0], META.front[1]);
    E.update();
    E.showCurves(META.recommended);
    E.ready = true;
    E.readyAt = performance.now();
    document.body.dataset.ready = "1";
  }

  const timer = setInterval(() => {
    const b = window.Bokeh;
    if (!b || !b.documents || !b.documents.length) return;
    doc = b.documents[0];
    const front = doc.get_model_by_name("front"), pc = doc.get_model_by_name("pc");
    if (!front || !pc || !b.index || !b.index.find_one(front) || !b.index.find_one(pc)) return;
    clearInterval(timer);
    init();
  }, 25);
})();
