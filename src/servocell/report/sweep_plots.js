// The brushing of a sweep report's scatter matrix (servocell/report/sweep_plots.py).
//
// The figure (layout, trace templates, sample columns) comes as JSON in
// #sweep-plot-spec. A trace template names its columns (x, y) and its group:
// "passed"/"failed" points, "all"/"failed"/"brushed" histogram bars. A box
// dragged across a factor's column brushes the range [lo, hi] of that factor:
// every point trace marks exactly the samples whose factor lies in it
// (selectedpoints), the "brushed" histograms show them, and #sweep-selection
// counts them and lists the failing ones. Samples are matched by their id.
(function () {
  "use strict";
  const spec = JSON.parse(document.getElementById("sweep-plot-spec").textContent);
  const gd = document.getElementById("sweep-plot");
  const out = document.getElementById("sweep-selection");
  const n = spec.samples.length;
  const all = Array.from({ length: n }, (_, i) => i);
  const failedRows = all.filter((i) => spec.failed[i]);

  // the rows (sample indices) each trace draws, in the order of its points
  const rowsOf = spec.traces.map((t) => {
    if (t.group === "failed") return failedRows;
    if (t.group === "passed") return all.filter((i) => !spec.failed[i]);
    return t.group === "all" ? all : [];
  });

  function values(name, rows) {
    const col = spec.columns[name];
    return rows.map((i) => col[i]);
  }

  function plotlyTrace(t, rows) {
    const trace = Object.assign({}, t);
    delete trace.group;
    for (const axis of ["x", "y"]) {
      if (typeof t[axis] === "string") trace[axis] = values(t[axis], rows);
    }
    if (t.type !== "histogram") trace.customdata = rows.map((i) => spec.samples[i]);
    return trace;
  }

  const state = { factor: null, lo: null, hi: null, rows: [] };

  function cell(row, text) {
    const td = document.createElement(row ? "td" : "th");
    td.textContent = text;
    return td;
  }

  function format(v) {
    return v === null || v === undefined ? "\u2014" : Number(v).toPrecision(4);
  }

  function showSelection() {
    out.replaceChildren();
    const p = document.createElement("p");
    if (state.factor === null) {
      p.className = "muted";
      p.textContent = "No brush: drag across a parameter's column.";
      out.append(p);
      return;
    }
    const failing = state.rows.filter((i) => spec.failed[i]);
    const unit = spec.factors.find((f) => f.name === state.factor).unit;
    const count = document.createElement("span");
    count.className = "count";
    count.textContent =
      `${state.rows.length} of ${n} samples with ${state.factor} in ` +
      `[${format(state.lo)}, ${format(state.hi)}]${unit ? " " + unit : ""}, ` +
      `${failing.length} failing`;
    p.append(count);
    out.append(p);
    if (!failing.length) return;
    const flags = Object.keys(spec.flags);
    const factors = spec.factors.map((f) => f.name);
    const table = document.createElement("table");
    table.className = "data";
    table.id = "sweep-failing";
    const head = document.createElement("tr");
    for (const h of ["sample", ...flags, ...factors]) head.append(cell(false, h));
    const thead = document.createElement("thead");
    thead.append(head);
    const body = document.createElement("tbody");
    for (const i of failing.slice(0, spec.max_listed)) {
      const tr = document.createElement("tr");
      tr.dataset.sample = String(spec.samples[i]);
      tr.append(cell(true, String(spec.samples[i])));
      for (const f of flags) {
        const v = spec.flags[f][i];
        tr.append(cell(true, v === null ? "\u2014" : String(v)));
      }
      for (const f of factors) tr.append(cell(true, format(spec.columns[f][i])));
      body.append(tr);
    }
    table.append(thead, body);
    if (failing.length > spec.max_listed) {
      const more = document.createElement("p");
      more.className = "muted";
      more.textContent =
        `The first ${spec.max_listed} of the ${failing.length} failing samples are listed.`;
      out.append(more);
    }
    const wrap = document.createElement("div");
    wrap.className = "scroll";
    wrap.append(table);
    out.append(wrap);
  }

  const pointTraces = spec.traces.flatMap((t, k) => (t.type !== "histogram" ? [k] : []));
  const brushedOf = (axis) =>
    spec.traces.flatMap((t, k) =>
      t.group === "brushed" && typeof t[axis] === "string" ? [k] : []
    );
  const brushedX = brushedOf("x"); // the factors' histograms
  const brushedY = brushedOf("y"); // the metrics' (horizontal) histograms

  // mark the brushed samples in every panel
  function apply() {
    const on = state.factor !== null;
    const chosen = new Set(state.rows);
    const selectedpoints = pointTraces.map((k) =>
      on ? rowsOf[k].flatMap((i, j) => (chosen.has(i) ? [j] : [])) : null
    );
    const bars = (traces, axis) =>
      traces.map((k) => (on ? values(spec.traces[k][axis], state.rows) : []));
    showSelection();
    return Plotly.restyle(gd, { selectedpoints }, pointTraces)
      .then(() => Plotly.restyle(gd, { x: bars(brushedX, "x") }, brushedX))
      .then(() => Plotly.restyle(gd, { y: bars(brushedY, "y") }, brushedY));
  }

  // brush [lo, hi] of a factor (the page's own handler calls it on a box drag)
  function brush(factor, lo, hi) {
    const col = spec.columns[factor];
    state.factor = factor;
    state.lo = Math.min(lo, hi);
    state.hi = Math.max(lo, hi);
    state.rows = all.filter((i) => col[i] !== null && col[i] >= state.lo && col[i] <= state.hi);
    return apply();
  }

  function clear() {
    state.factor = null;
    state.rows = [];
    return apply();
  }

  function onSelected(ev) {
    if (!ev || !ev.range) return; // a click, not a box
    const axis = Object.keys(ev.range).find((k) => k in spec.axis_factor);
    if (axis === undefined) return; // a metric's histogram: its x is a count
    const [a, b] = ev.range[axis];
    brush(spec.axis_factor[axis], a, b);
  }

  Plotly.newPlot(
    gd,
    spec.traces.map((t, k) => plotlyTrace(t, rowsOf[k])),
    spec.layout,
    spec.config
  ).then(() => {
    gd.on("plotly_selected", onSelected);
    gd.on("plotly_deselect", clear);
    gd.dataset.ready = "true";
  });

  // read back by the browser test; the samples marked in every panel come from gd.data
  window.servocellSweep = {
    brush,
    clear,
    selection: () => ({
      factor: state.factor,
      lo: state.lo,
      hi: state.hi,
      samples: state.rows.map((i) => spec.samples[i]),
    }),
  };
})();
