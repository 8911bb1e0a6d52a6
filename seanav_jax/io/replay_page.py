"""A self-contained HTML replay of one trial: the arena from above on a <canvas>, with a
time slider and play/pause. Script, style and data (JSON) are inline; nothing is fetched,
so the file opens offline.

Drawn per frame: walls and obstacles, the trajectory so far (contacts in red), the 31 rays,
the goal with its d_sigma circle, the robot footprint (filled) and the expanded collision
shape (dashed; red while it touches an obstacle), plus the commands against the step.
"""
from __future__ import annotations

import html
import json
import os

import numpy as np

from seanav_jax.envs.scenes import N_WALLS
from seanav_jax.envs.types import Scene

# Exact colours the page fills with; tests count them in a screenshot.
ROBOT_RGB = (31, 79, 216)
OBSTACLE_RGB = (200, 120, 60)
WALL_RGB = (110, 110, 118)


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(rgb)


def replay_data(scene: Scene, trajectory: dict, *, body_circles, expanded_circles, fov, ray_max: float,
                dt: float, d_sigma: float, title: str, meta: dict | None = None) -> dict:
    """The page's data as a JSON-ready dict (lengths m, angles rad, rounded to 0.1 mm).

    scene: one Scene; trajectory: a dict of ``trajectory.trial_trajectories``; body_circles /
    expanded_circles: (centres (C, 2), radii (C,)) in the body frame (``base.body_circles``).
    """
    o = scene.obstacles
    active = np.asarray(o.active, bool)
    center, half, yaw, circle = (np.asarray(o.center, np.float64), np.asarray(o.half, np.float64),
                                 np.asarray(o.yaw, np.float64), np.asarray(o.is_circle, bool))
    obstacles = [{"kind": "wall" if i < N_WALLS else ("pillar" if circle[i] else "box"),
                  "c": center[i].round(4).tolist(), "h": half[i].round(4).tolist(), "yaw": round(float(yaw[i]), 5)}
                 for i in np.flatnonzero(active)]
    pose = np.asarray(trajectory["pose"], np.float64)
    rays = np.asarray(trajectory["rays"], np.float64)
    command = np.asarray(trajectory["command"], np.float64)
    if pose.ndim != 2 or pose.shape[1] != 3 or rays.shape[0] != pose.shape[0] or command.shape != (len(pose) - 1, 3):
        raise ValueError(f"trajectory shapes pose {pose.shape}, rays {rays.shape}, command {command.shape}; "
                         "valid: pose (T + 1, 3), rays (T + 1, R), command (T, 3)")
    circles = lambda c: [[round(float(x), 4), round(float(y), 4), round(float(r), 4)] for (x, y), r in zip(*c)]
    collision = np.asarray(trajectory["collision"], bool)
    return {
        "title": title, "dt": dt, "d_sigma": d_sigma, "ray_max": ray_max,
        "ray_angles": np.linspace(fov[0], fov[1], rays.shape[1]).round(5).tolist(),
        "half_size": np.asarray(scene.half_size, np.float64).round(4).tolist(),
        "origin": np.asarray(scene.origin, np.float64).round(4).tolist(),
        "obstacles": obstacles,
        "body": circles(body_circles), "expanded": circles(expanded_circles),
        "goal": np.asarray(trajectory["goal"], np.float64).round(4).tolist(),
        "pose": pose.round(4).tolist(), "rays": rays.round(3).tolist(), "command": command.round(4).tolist(),
        "collision": collision.astype(int).tolist(),
        "goal_dist": np.asarray(trajectory["goal_dist"], np.float64).round(3).tolist(),
        "success": bool(trajectory["success"]), "steps": int(trajectory["steps"]),
        "colors": {"robot": _hex(ROBOT_RGB), "obstacle": _hex(OBSTACLE_RGB), "wall": _hex(WALL_RGB)},
        "meta": meta or {},
    }


_STYLE = """
body { font: 14px system-ui, sans-serif; margin: 12px; background: #fafafa; color: #222; }
#bar { display: flex; gap: 10px; align-items: center; margin: 6px 0; }
#t { width: 560px; } canvas { background: #fff; border: 1px solid #ccc; display: block; }
#info { font-family: ui-monospace, monospace; white-space: pre; font-size: 12px; }
.key span { display: inline-block; width: 12px; height: 12px; margin: 0 4px 0 10px; vertical-align: middle; }
"""

_SCRIPT = r"""
"use strict";
const D = JSON.parse(document.getElementById("replay-data").textContent);
const arena = document.getElementById("arena"), chart = document.getElementById("chart");
const ctx = arena.getContext("2d"), cctx = chart.getContext("2d");
const slider = document.getElementById("t"), button = document.getElementById("play");
const T = D.pose.length - 1;
slider.max = T;
const margin = 0.4;
const W = arena.width, H = arena.height;
const scale = Math.min(W / (2 * D.half_size[0] + 2 * margin), H / (2 * D.half_size[1] + 2 * margin));
const X = x => W / 2 + (x - D.origin[0]) * scale;
const Y = y => H / 2 - (y - D.origin[1]) * scale;

function toWorld(p, bx, by) {
  const c = Math.cos(p[2]), s = Math.sin(p[2]);
  return [p[0] + c * bx - s * by, p[1] + s * bx + c * by];
}
function disc(x, y, r) { ctx.beginPath(); ctx.arc(X(x), Y(y), r * scale, 0, 2 * Math.PI); }

function drawObstacles() {
  for (const o of D.obstacles) {
    ctx.fillStyle = o.kind === "wall" ? D.colors.wall : D.colors.obstacle;
    if (o.kind === "pillar") { disc(o.c[0], o.c[1], o.h[0]); ctx.fill(); continue; }
    ctx.save();
    ctx.translate(X(o.c[0]), Y(o.c[1]));
    ctx.rotate(-o.yaw);
    ctx.fillRect(-o.h[0] * scale, -o.h[1] * scale, 2 * o.h[0] * scale, 2 * o.h[1] * scale);
    ctx.restore();
  }
}

function drawFrame(t) {
  const p = D.pose[t];
  ctx.fillStyle = "#ffffff"; ctx.fillRect(0, 0, W, H);
  // the trajectory so far, contacts in red
  ctx.strokeStyle = "#444"; ctx.lineWidth = 1.5; ctx.beginPath();
  for (let i = 0; i <= t; i++) { const q = D.pose[i]; i ? ctx.lineTo(X(q[0]), Y(q[1])) : ctx.moveTo(X(q[0]), Y(q[1])); }
  ctx.stroke();
  ctx.fillStyle = "#e01010";
  for (let i = 0; i <= t; i++) if (D.collision[i]) { const q = D.pose[i]; ctx.fillRect(X(q[0]) - 2, Y(q[1]) - 2, 4, 4); }
  // rays from the trunk centre; their hits as dots
  ctx.lineWidth = 1;
  D.ray_angles.forEach((a, k) => {
    const d = D.rays[t][k], e = [p[0] + d * Math.cos(p[2] + a), p[1] + d * Math.sin(p[2] + a)];
    ctx.strokeStyle = d < D.ray_max ? "rgba(0,150,60,0.55)" : "rgba(0,150,60,0.18)";
    ctx.beginPath(); ctx.moveTo(X(p[0]), Y(p[1])); ctx.lineTo(X(e[0]), Y(e[1])); ctx.stroke();
    if (d < D.ray_max) { ctx.fillStyle = "#0a8a3a"; ctx.fillRect(X(e[0]) - 1.5, Y(e[1]) - 1.5, 3, 3); }
  });
  drawObstacles();
  // start and goal
  const s = D.pose[0];
  ctx.strokeStyle = "#444"; ctx.lineWidth = 1.5; disc(s[0], s[1], 0.12); ctx.stroke();
  ctx.strokeStyle = "#1aa34a"; ctx.setLineDash([4, 4]); disc(D.goal[0], D.goal[1], D.d_sigma); ctx.stroke();
  ctx.setLineDash([]); ctx.fillStyle = "#1aa34a"; disc(D.goal[0], D.goal[1], 0.1); ctx.fill();
  // the footprint, then the expanded collision shape around it
  ctx.fillStyle = D.colors.robot;
  for (const [bx, by, r] of D.body) { const w = toWorld(p, bx, by); disc(w[0], w[1], r); ctx.fill(); }
  const hit = D.collision[t] > 0;
  ctx.strokeStyle = hit ? "#e01010" : "#f2a900"; ctx.lineWidth = hit ? 3 : 1.5; ctx.setLineDash([5, 3]);
  for (const [bx, by, r] of D.expanded) { const w = toWorld(p, bx, by); disc(w[0], w[1], r); ctx.stroke(); }
  ctx.setLineDash([]);
  const nose = toWorld(p, 0.3, 0);
  ctx.strokeStyle = "#ffffff"; ctx.lineWidth = 2; ctx.beginPath();
  ctx.moveTo(X(p[0]), Y(p[1])); ctx.lineTo(X(nose[0]), Y(nose[1])); ctx.stroke();
  drawChart(t);
  const c = t < T ? D.command[t] : (T > 0 ? D.command[T - 1] : [0, 0, 0]);
  document.getElementById("info").textContent =
    `t ${(t * D.dt).toFixed(2)} s  step ${t}/${T}  x ${p[0].toFixed(2)} y ${p[1].toFixed(2)} yaw ${p[2].toFixed(2)}  ` +
    `cmd (${c.map(v => v.toFixed(2)).join(", ")})  goal ${D.goal_dist[t].toFixed(2)} m  ${hit ? "CONTACT" : ""}`;
}

function drawChart(t) {
  const w = chart.width, h = chart.height, lo = -2.2, hi = 2.2;
  cctx.fillStyle = "#ffffff"; cctx.fillRect(0, 0, w, h);
  const cx = i => 30 + (w - 40) * i / Math.max(T, 1), cy = v => h - 10 - (h - 20) * (v - lo) / (hi - lo);
  cctx.strokeStyle = "#ddd"; cctx.beginPath(); cctx.moveTo(30, cy(0)); cctx.lineTo(w - 10, cy(0)); cctx.stroke();
  ["#1f77b4", "#ff7f0e", "#2ca02c"].forEach((col, j) => {
    cctx.strokeStyle = col; cctx.beginPath();
    D.command.forEach((c, i) => i ? cctx.lineTo(cx(i), cy(c[j])) : cctx.moveTo(cx(i), cy(c[j])));
    cctx.stroke();
  });
  cctx.strokeStyle = "#000"; cctx.beginPath(); cctx.moveTo(cx(t), 5); cctx.lineTo(cx(t), h - 5); cctx.stroke();
  cctx.fillStyle = "#333"; cctx.font = "11px sans-serif";
  cctx.fillText("2", 12, cy(2) + 4); cctx.fillText("0", 12, cy(0) + 4); cctx.fillText("-2", 8, cy(-2) + 4);
}

let playing = false, last = null, acc = 0;
function tick(now) {
  if (!playing) return;
  if (last !== null) acc += (now - last) / 1000 * Number(document.getElementById("speed").value) / D.dt;
  last = now;
  const n = Math.floor(acc);
  if (n > 0) {
    acc -= n;
    const t = Math.min(T, Number(slider.value) + n);
    slider.value = t; drawFrame(t);
    if (t >= T) { setPlaying(false); return; }
  }
  requestAnimationFrame(tick);
}
function setPlaying(on) {
  playing = on; button.textContent = on ? "pause" : "play"; last = null; acc = 0;
  if (on) { if (Number(slider.value) >= T) slider.value = 0; requestAnimationFrame(tick); }
}
button.addEventListener("click", () => setPlaying(!playing));
slider.addEventListener("input", () => drawFrame(Number(slider.value)));
document.addEventListener("keydown", e => {
  if (e.key === " ") { e.preventDefault(); setPlaying(!playing); }
  if (e.key === "ArrowRight" || e.key === "ArrowLeft") {
    slider.value = Math.max(0, Math.min(T, Number(slider.value) + (e.key === "ArrowRight" ? 1 : -1)));
    drawFrame(Number(slider.value));
  }
});
// "#t=120" or "#t=end" in the address opens that frame
const m = /t=(\d+|end)/.exec(location.hash);
const t0 = m ? (m[1] === "end" ? T : Math.min(T, Number(m[1]))) : 0;
slider.value = t0;
drawFrame(t0);
"""


def replay_html(data: dict) -> str:
    """The page for ``replay_data(...)``: one HTML string with everything inline."""
    payload = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")  # nothing in it can end the <script>
    c = data["colors"]
    outcome = (f"reached the goal at {data['steps'] * data['dt']:.2f} s" if data["success"]
               else f"timeout after {data['steps'] * data['dt']:.2f} s")
    contact = " with contact" if any(data["collision"]) else ", no contact"
    title = html.escape(data["title"])
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title><style>{_STYLE}</style></head>
<body>
<div><b>{title}</b> &mdash; {html.escape(outcome + contact)}</div>
<canvas id="arena" width="760" height="760"></canvas>
<div id="bar"><button id="play">play</button><input id="t" type="range" min="0" max="0" value="0" step="1">
<select id="speed"><option value="0.5">0.5x</option><option value="1" selected>1x</option><option value="2">2x</option><option value="4">4x</option></select></div>
<div id="info"></div>
<canvas id="chart" width="760" height="150"></canvas>
<div class="key"><span style="background:{c['robot']}"></span>footprint<span style="border:2px dashed #f2a900;box-sizing:border-box"></span>expanded shape<span style="background:{c['obstacle']}"></span>obstacle<span style="background:{c['wall']}"></span>wall<span style="background:#1aa34a"></span>goal<span style="background:rgba(0,150,60,0.55)"></span>rays</div>
<div class="key"><span style="background:#1f77b4"></span>cx (m/s)<span style="background:#ff7f0e"></span>cy (m/s)<span style="background:#2ca02c"></span>cyaw (rad/s)</div>
<script type="application/json" id="replay-data">{payload}</script>
<script>{_SCRIPT}</script>
</body></html>
"""


def write_replay(path, data: dict) -> str:
    """Write ``replay_html(data)`` to ``path`` atomically; returns the path."""
    path = os.fspath(path)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(replay_html(data))
    os.replace(tmp, path)
    return path
