// The HTML report's script (toggledyn.report.html): animations and plots.
(function(){
"use strict";
var R = window.toggledynReport = {plots: 0, plotsRendered: 0, animations: [], errors: []};
window.addEventListener("error", function(e){ R.errors.push(String(e.message)); });
function data(id){ return JSON.parse(document.getElementById(id).textContent); }
var NS = "http://www.w3.org/2000/svg";
function el(parent, tag, attrs){
  var e = document.createElementNS(NS, tag);
  for (var k in attrs) e.setAttribute(k, attrs[k]);
  parent.appendChild(e); return e;
}
function pts(list){ return list.map(function(p){ return p[0] + "," + p[1]; }).join(" "); }
function zigzag(a, b, amp){
  var dx = b[0]-a[0], dy = b[1]-a[1], L = Math.hypot(dx, dy) || 1e-12;
  var nx = -dy/L, ny = dx/L, out = [a], n = 10;
  for (var i = 1; i < n; i++){
    var f = 0.1 + 0.8*i/n, s = (i % 2 ? 1 : -1)*amp;
    out.push([a[0]+dx*f+nx*s, a[1]+dy*f+ny*s]);
  }
  out.push(b); return out;
}
function Anim(root, g){
  var self = this, svg = root.querySelector(".td-anim-svg");
  var bars = root.querySelector(".td-anim-bars");
  var b = g.bounds, W = b[1]-b[0], H = b[3]-b[2], S = Math.max(W, H);
  svg.setAttribute("viewBox", [b[0], -b[3], W, H].join(" "));
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
  var top = el(svg, "g", {transform: "scale(1,-1)"});
  var lw = 0.006*S;
  g.ground.forEach(function(p){
    el(top, "rect", {x: p.xy[0]-lw*1.5, y: p.xy[1]-lw*1.5, width: lw*3, height: lw*3,
                     fill: p.pivot ? "#555" : "#aaa"});
  });
  var guides = g.guides.map(function(){ return el(top, "polyline", {fill: "none",
      stroke: "#999", "stroke-width": lw*0.6, "stroke-dasharray": lw*2}); });
  var springs = g.springs.map(function(){ return el(top, "polyline", {fill: "none",
      stroke: "#2a7", "stroke-width": lw*0.5}); });
  var dampers = g.dampers.map(function(){ return el(top, "polyline", {fill: "none",
      stroke: "#a62", "stroke-width": lw*0.9}); });
  var contacts = g.contacts.map(function(){ return el(top, "polyline", {fill: "none",
      stroke: "#d22", "stroke-width": lw*0.4}); });
  var bodies = g.bodies.map(function(bd){
    return el(top, bd.closed ? "polygon" : "polyline", {fill: bd.closed ? bd.color : "none",
      "fill-opacity": 0.35, stroke: bd.color, "stroke-width": bd.shape === "bar" ? lw*1.4 : lw*0.7,
      "stroke-linejoin": "round", "stroke-linecap": "round",
      "stroke-dasharray": bd.locked ? lw*1.5 : "none"});
  });
  var pins = g.pins.map(function(){ return el(top, "circle", {r: lw*0.9, fill: "#fff",
      stroke: "#222", "stroke-width": lw*0.4}); });
  var names = g.energy.names, emax = g.energy.max || 1;
  bars.setAttribute("viewBox", "0 0 400 " + (14*names.length + 6));
  var rects = names.map(function(n, i){
    var t = el(bars, "text", {x: 2, y: 14*i + 13, "font-size": 10}); t.textContent = n;
    return el(bars, "rect", {x: 80, y: 14*i + 4, height: 10, width: 0, fill: "#69c"});
  });
  var vals = names.map(function(n, i){
    return el(bars, "text", {x: 82, y: 14*i + 13, "font-size": 9}); });
  // the travel curve with a cursor at the frame's time
  var trav = root.querySelector(".td-anim-travel"), cursor = null;
  if (trav && g.travel.t.length > 1){
    var tt = g.travel.t, vv = g.travel.values, t0 = tt[0], t1 = tt[tt.length - 1] || 1;
    var lo = Math.min.apply(null, vv), hi = Math.max.apply(null, vv), span = (hi - lo) || 1;
    var X = function(t){ return 40 + 350*(t - t0)/((t1 - t0) || 1); };
    var Y = function(v){ return 90 - 80*(v - lo)/span; };
    trav.setAttribute("viewBox", "0 0 400 100");
    el(trav, "polyline", {fill: "none", stroke: "#36c", "stroke-width": 1,
      points: tt.map(function(t, i){ return X(t) + "," + Y(vv[i]); }).join(" ")});
    var lab = el(trav, "text", {x: 2, y: 10, "font-size": 8}); lab.textContent = g.travel.channel;
    cursor = el(trav, "line", {y1: 5, y2: 95, stroke: "#c33", "stroke-width": 1});
    self.cursorX = X;
  }
  var slider = root.querySelector(".td-slider"), counter = root.querySelector(".td-counter");
  var button = root.querySelector(".td-play");
  slider.max = g.frames.length - 1;
  self.frame = 0; self.playing = false; self.n = g.frames.length;
  self.show = function(k){
    var f = g.frames[k]; self.frame = k;
    f.bodies.forEach(function(p, i){ bodies[i].setAttribute("points", pts(p)); });
    f.pins.forEach(function(p, i){ pins[i].setAttribute("cx", p[0]); pins[i].setAttribute("cy", p[1]); });
    f.guides.forEach(function(p, i){ guides[i].setAttribute("points", pts(p)); });
    f.springs.forEach(function(p, i){ springs[i].setAttribute("points", pts(zigzag(p[0], p[1], lw*1.2))); });
    f.dampers.forEach(function(p, i){ dampers[i].setAttribute("points", pts(p)); });
    f.contacts.forEach(function(p, i){ contacts[i].setAttribute("points", pts(p)); });
    f.energy.forEach(function(v, i){
      rects[i].setAttribute("width", Math.max(0, 300*Math.abs(v)/emax));
      rects[i].setAttribute("fill", v < 0 ? "#c66" : "#69c");
      vals[i].setAttribute("x", 84 + Math.max(0, 300*Math.abs(v)/emax));
      vals[i].textContent = v.toFixed(3) + " J";
    });
    var tu = g.travel.unit === "m" ? [1e3, "mm"] : (g.travel.unit === "rad" ? [180/Math.PI, "deg"] : [1, g.travel.unit]);
    counter.textContent = "frame " + (k + 1) + "/" + self.n + "  t = " + (f.t*1e3).toFixed(2) +
      " ms  " + g.travel.channel + " = " + (f.travel*tu[0]).toFixed(3) + " " + tu[1];
    if (cursor){ var cx = self.cursorX(f.t); cursor.setAttribute("x1", cx); cursor.setAttribute("x2", cx); }
    slider.value = k; root.setAttribute("data-frame", k);
  };
  var last = 0, dt = 1000/(g.fps || 25);
  function tick(ts){
    if (!self.playing) return;
    if (ts - last >= dt){ last = ts; self.show((self.frame + 1) % self.n); }
    window.requestAnimationFrame(tick);
  }
  self.play = function(){ if (self.playing) return; self.playing = true; button.textContent = "pause";
    root.setAttribute("data-playing", "1"); window.requestAnimationFrame(tick); };
  self.pause = function(){ self.playing = false; button.textContent = "play";
    root.setAttribute("data-playing", "0"); };
  button.addEventListener("click", function(){ self.playing ? self.pause() : self.play(); });
  slider.addEventListener("input", function(){ self.pause(); self.show(parseInt(slider.value, 10)); });
  self.show(0);
}
document.querySelectorAll(".td-anim").forEach(function(root){
  try { R.animations.push(new Anim(root, data(root.id + "-data"))); }
  catch (e) { R.errors.push("animation " + root.id + ": " + e); console.error(e); }
});
document.querySelectorAll(".td-plot").forEach(function(div){
  R.plots += 1;
  try {
    var f = data(div.id + "-data");
    Plotly.newPlot(div, f.data, f.layout, {responsive: true, displaylogo: false})
      .then(function(){ R.plotsRendered += 1; div.setAttribute("data-rendered", "1"); },
            function(e){ R.errors.push("plot " + div.id + ": " + e); console.error(e); });
  } catch (e) { R.errors.push("plot " + div.id + ": " + e); console.error(e); }
});
})();
