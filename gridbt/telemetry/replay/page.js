// gridbt replay: scrub through a recorded run. Everything it needs is in #run-data.
"use strict";
(function () {
  const D = JSON.parse(document.getElementById("run-data").textContent);
  const NS = "http://www.w3.org/2000/svg";
  const $ = (id) => document.getElementById(id);
  const STATUS = { "-": "INVALID", R: "RUNNING", S: "SUCCESS", F: "FAILURE" };
  const COMPOSITES = new Set(["Sequence", "Selector", "Parallel"]);
  const ticks = D.ticks;
  const map = D.map;
  let cur = 0;
  let playing = false;
  let simT = 0;
  let lastFrame = null;

  function el(tag, attrs, parent) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  const fmt = (v, nd) => (v === null || v === undefined ? "–" : Number(v).toFixed(nd));
  const P = (xy) => xy[0] + "," + -xy[1];  // world mm (y north) -> svg (y down)

  // ----- the map: tape, nodes, obstacles (static), routes and blocked edges (per tick)
  function setupMap() {
    const pts = Object.values(map.nodes);
    for (const ob of map.obstacles || []) pts.push(ob.center_mm);
    for (const t of ticks) if (t.p) pts.push(t.p);
    const xs = pts.map((p) => p[0]), ys = pts.map((p) => p[1]);
    const pad = 450;
    const x0 = Math.min(...xs) - pad, x1 = Math.max(...xs) + pad;
    const y0 = Math.min(...ys) - pad, y1 = Math.max(...ys) + pad;
    $("map").setAttribute("viewBox", [x0, -y1, x1 - x0, y1 - y0].join(" "));
    const span = Math.max(x1 - x0, y1 - y0);
    const tape = $("tape");
    for (const [a, b] of map.edges) {
      el("line", { class: "edge", "stroke-width": span / 120, x1: map.nodes[a][0],
                   y1: -map.nodes[a][1], x2: map.nodes[b][0], y2: -map.nodes[b][1] }, tape);
    }
    const labels = $("labels");
    const big = Object.keys(map.nodes).length > 40;
    for (const [name, xy] of Object.entries(map.nodes)) {
      el("circle", { class: "node-dot", cx: xy[0], cy: -xy[1], r: span / 220 }, labels);
      if (big && name !== map.start.node && name !== map.goal.node) continue;
      const t = el("text", { class: "node-label" + (name === map.goal.node ? " goal" : ""),
                             x: xy[0] + span / 110, y: -xy[1] - span / 110 }, labels);
      t.style.fontSize = span / (big ? 40 : 26) + "px";
      t.textContent = name;
    }
    const obs = $("obstacles");
    (map.obstacles || []).forEach((ob, k) => {
      let e;
      if (ob.shape === "box") {
        const [w, h] = ob.size_mm;
        e = el("rect", { x: ob.center_mm[0] - w / 2, y: -ob.center_mm[1] - h / 2,
                         width: w, height: h }, obs);
      } else {
        e = el("circle", { cx: ob.center_mm[0], cy: -ob.center_mm[1], r: ob.radius_mm }, obs);
      }
      e.setAttribute("class", "obstacle");
      e.dataset.k = k;
    });
    $("path").setAttribute("stroke-width", span / 400);
    $("robot-body").setAttribute("r", map.robot_radius_mm || 200);
    $("robot-body").setAttribute("stroke-width", span / 300);
    $("robot-heading").setAttribute("stroke-width", span / 180);
    $("robot-heading").setAttribute("x2", (map.robot_radius_mm || 200) * 1.4);
    $("path-label").textContent = map.pose === "truth" ? "driven (ground truth)"
      : "driven (odometry)";
    $("map").dataset.span = span;
  }

  function lastBefore(list, i) {  // list of [tickIndex, value], sorted by tick index
    let out = null;
    for (const [j, v] of list) { if (j <= i) out = v; else break; }
    return out;
  }

  let drawnRoutes = -1, drawnBlocked = null;
  function drawRoutes(i) {
    const upto = D.routes.filter(([j]) => j <= i);
    if (upto.length !== drawnRoutes) {
      drawnRoutes = upto.length;
      const g = $("routes");
      g.textContent = "";
      const span = Number($("map").dataset.span);
      // the last route is being driven; one that a re-plan of its leg replaced was
      // abandoned; one that the next leg's first plan followed is done (a stop mission)
      upto.forEach(([, route], k) => {
        if (route.length < 2) return;
        const state = k === upto.length - 1 ? "current" : upto[k + 1][2] ? "abandoned" : "done";
        el("polyline", { class: "route " + state,
                         points: route.map((n) => P(map.nodes[n])).join(" "),
                         "stroke-width": span / (state === "current" ? 45 : 80),
                         "stroke-dasharray": state === "abandoned"
                           ? span / 40 + " " + span / 60 : "" }, g);
      });
    }
    const blocked = lastBefore(D.blocked, i) || map.blocked || [];
    const key = JSON.stringify(blocked);
    if (key !== drawnBlocked) {
      drawnBlocked = key;
      const g = $("blocked");
      g.textContent = "";
      const span = Number($("map").dataset.span);
      for (const [a, b] of blocked) {
        el("line", { class: "blocked-edge", "stroke-width": span / 250, x1: map.nodes[a][0],
                     y1: -map.nodes[a][1], x2: map.nodes[b][0], y2: -map.nodes[b][1] }, g);
      }
    }
  }

  function drawObstacles(t) {
    for (const e of $("obstacles").children) {
      const ob = map.obstacles[Number(e.dataset.k)];
      const on = ob.appear_s <= t && (ob.leave_s === null || t < ob.leave_s);
      e.setAttribute("class", "obstacle" + (on ? "" : " gone"));
    }
  }

  function drawRobot(i) {
    const pts = [];
    for (let k = 0; k <= i; k++) if (ticks[k].p) pts.push(P(ticks[k].p));
    $("path").setAttribute("points", pts.join(" "));
    const p = ticks[i].p;
    const robot = $("robot");
    if (!p) { robot.setAttribute("visibility", "hidden"); return; }
    robot.setAttribute("visibility", "visible");
    const phi = p[2] === null ? 0 : p[2];
    robot.setAttribute("transform", `translate(${p[0]},${-p[1]}) rotate(${-phi})`);
    robot.dataset.x = p[0];
    robot.dataset.y = p[1];
    robot.dataset.phi = phi;
  }

  // ----- the tree: one list per structure version, statuses per tick
  let treeVersion = -1;
  function drawTree(i) {
    const t = ticks[i];
    const box = $("tree");
    if (t.tv !== treeVersion) {
      treeVersion = t.tv;
      box.textContent = "";
      const nodes = D.trees[t.tv] || [];
      if (!nodes.length) {
        const e = document.createElement("div");
        e.className = "empty";
        e.textContent = "no tree in this trace (recorded by an older gridbt)";
        box.appendChild(e);
      }
      for (const n of nodes) {
        const e = document.createElement("div");
        e.className = "node";
        e.style.paddingLeft = 4 + 16 * n.depth + "px";
        e.textContent = n.name;
        e.title = n.kind;
        e.dataset.id = n.id;
        e.dataset.kind = n.kind;
        box.appendChild(e);
      }
    }
    const nodes = D.trees[t.tv] || [];
    const rows = box.querySelectorAll(".node");
    let tip = -1;
    rows.forEach((e, k) => {
      const status = STATUS[t.st[k]] || "INVALID";
      const comp = COMPOSITES.has(nodes[k].kind);
      e.className = "node " + status + (comp ? " composite" : "");
      e.dataset.status = status;
      if (status === "RUNNING" && nodes[k].name === t.a) tip = k;
    });
    if (tip < 0) rows.forEach((e, k) => { if (nodes[k].name === t.a) tip = k; });
    if (tip >= 0) {
      rows[tip].classList.add("active");
      const panel = box.parentElement, r = rows[tip];
      if (r.offsetTop < panel.scrollTop || r.offsetTop + r.offsetHeight
          > panel.scrollTop + panel.clientHeight) {
        panel.scrollTop = r.offsetTop - panel.clientHeight / 2;
      }
    }
  }

  // ----- sensors and events
  function row(name, value) { return `<tr><th>${name}</th><td>${value}</td></tr>`; }
  function esc(s) {
    return String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;",
                                                    '"': "&quot;" })[c]);
  }
  function drawSensors(i) {
    const t = ticks[i];
    const xyz = (v, nd) => (v ? v.map((x) => fmt(x, nd)).join(", ") : "–");
    let html = "";
    html += row("where", esc(t.e ? "edge " + t.e.join("→") : "node " + (t.n || "–")));
    html += row(map.pose === "truth" ? "pose (truth)" : "pose (odometry)",
                t.p ? `${fmt(t.p[0], 0)}, ${fmt(t.p[1], 0)} mm · ${fmt(t.p[2], 1)}°` : "–");
    html += row("odometry", t.o ? `${fmt(t.o[0], 0)}, ${fmt(t.o[1], 0)} mm · ${fmt(t.o[2], 1)}°`
                                 : "–");
    html += row("set-point", t.sp ? `${xyz(t.sp.slice(0, 2), 0)} mm/s · ${fmt(t.sp[2], 1)}°/s`
                                   : "–");
    html += row("velocity", t.v ? `${xyz(t.v.slice(0, 2), 0)} mm/s · ${fmt(t.v[2], 1)}°/s` : "–");
    html += row("battery", t.b === null || t.b === undefined ? "–" : fmt(t.b, 2) + " V");
    html += row("bumper", t.bu ? "<b>PRESSED</b>" : t.bu === false ? "open" : "–");
    html += row("nearest IR", t.d === null || t.d === undefined ? "–" : fmt(t.d, 3) + " m");
    const l = t.l;
    html += row("line", !l ? "–" : l.lost ? "<b>lost</b>"
      : `offset ${fmt(l.offset_mm, 1)} mm · heading ${fmt(l.heading_deg, 1)}° · quality `
        + `${fmt(l.quality, 2)}${l.crossing ? " · crossing" : ""}`);
    $("sensors").innerHTML = html;
  }

  function setupEvents() {
    const list = $("events");
    for (const [i, t, level, text] of D.events) {
      const li = document.createElement("li");
      li.className = level;
      li.dataset.i = i;
      const kind = text.split(":")[0];
      li.innerHTML = `<span class="t">${fmt(t, 2)} s</span><span class="kind">${esc(kind)}</span>`
        + esc(text.slice(kind.length));
      list.appendChild(li);
    }
  }
  function drawEvents(i) {
    let shown = 0, lastShown = null;
    for (const li of $("events").children) {
      const j = Number(li.dataset.i);
      li.classList.toggle("future", j > i);
      li.classList.toggle("now", j === i);
      if (j <= i) { shown++; lastShown = li; }
    }
    $("event-count").textContent = `(${shown} of ${D.events.length})`;
    if (lastShown) {
      const box = $("events").parentElement;
      box.scrollTop = lastShown.offsetTop - box.clientHeight + 40;
    }
  }

  // ----- the timeline
  function show(i) {
    cur = Math.max(0, Math.min(ticks.length - 1, i));
    const t = ticks[cur];
    $("timeline").value = cur;
    $("active").textContent = t.a || "–";
    $("run-status").textContent = t.s;
    $("run-status").className = "pill " + t.s;
    $("clock").textContent = `${fmt(t.t, 2)} s / ${fmt(D.duration, 2)} s · tick ${t.k}`;
    drawRoutes(cur);
    drawObstacles(t.t);
    drawRobot(cur);
    drawTree(cur);
    drawSensors(cur);
    drawEvents(cur);
    document.body.dataset.tick = cur;
  }

  function setPlaying(on) {
    playing = on && cur < ticks.length - 1;
    $("play").textContent = playing ? "Pause" : "Play";
    if (playing) { simT = ticks[cur].t; lastFrame = null; requestAnimationFrame(frame); }
  }
  function frame(now) {
    if (!playing) return;
    if (lastFrame !== null) {
      simT += ((now - lastFrame) / 1000) * Number($("speed").value);
      let i = cur;
      while (i + 1 < ticks.length && ticks[i + 1].t <= simT) i++;
      if (i !== cur) show(i);
      if (cur >= ticks.length - 1) { setPlaying(false); return; }
    }
    lastFrame = now;
    requestAnimationFrame(frame);
  }

  setupMap();
  setupEvents();
  $("timeline").max = ticks.length - 1;
  $("timeline").addEventListener("input", (e) => { show(Number(e.target.value)); });
  $("play").addEventListener("click", () => setPlaying(!playing));
  $("step-back").addEventListener("click", () => { setPlaying(false); show(cur - 1); });
  $("step-fwd").addEventListener("click", () => { setPlaying(false); show(cur + 1); });
  $("speed").addEventListener("change", () => { if (playing) simT = ticks[cur].t; });
  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "SELECT" || e.target.tagName === "INPUT") return;
    if (e.key === " ") { e.preventDefault(); setPlaying(!playing); }
    if (e.key === "ArrowLeft") { setPlaying(false); show(cur - 1); }
    if (e.key === "ArrowRight") { setPlaying(false); show(cur + 1); }
  });
  show(0);
})();
