// Drawing the RTS: the map, marines, hp bars, shots, deaths, range circles, a minimap; for a
// player also the selection, order markers and the drag box.
//
// `draw(ctx, w, h, scene, dt)` draws one animation frame from two game frames (the previous and
// the current one, positions blended by `scene.alpha`); live and replay views call it alike.
// The camera is "fit to units" (eased), the whole map, or manual (wheel zoom, panning, centring
// on a group).  `transform` is the one of the last drawn frame: `toWorld` maps a canvas point
// with it, so clicks hit what is on screen.

import { TEAM_COLORS, TEAM_COLORS_DIM, clamp } from './common.js';

const DEATH_FADE_TICKS = 30;
const SHOT_TRAIL_TICKS = 2;
const FIT_MARGIN_CELLS = 10;
const FIT_MIN_SPAN = 40;
const CAMERA_TIME_CONSTANT_S = 0.35;
const MIN_SCALE = 0.5; // px per cell
const MAX_SCALE = 40;
const MARKER_MS = 900;
const SELECTED_COLOR = '#6dff8a';

export class RtsRenderer {
  constructor(model) {
    this.model = model;
    this.camera = null; // {x, y, logScale}: the world point at the canvas centre, log(px per cell)
    this.manual = false; // the camera stays where the viewer put it
    this.transform = null; // {s, ox, oy}: canvas px = o + world * s, as last drawn
    this.minimap = null; // {x, y, w, h, k}: where the minimap was last drawn
    this.w = 1;
    this.h = 1;
  }

  /** A canvas point (CSS px) in map coordinates (cells, fractional), by the last drawn frame. */
  toWorld(px, py) {
    const t = this.transform;
    if (!t) return null;
    return { x: (px - t.ox) / t.s, y: (py - t.oy) / t.s };
  }

  /** The map point under a canvas point on the minimap, or null when it is not on the minimap. */
  minimapToWorld(px, py) {
    const m = this.minimap;
    if (!m || px < m.x || py < m.y || px > m.x + m.w || py > m.y + m.h) return null;
    return { x: (px - m.x) / m.k, y: (py - m.y) / m.k };
  }

  /** Zoom by `factor` keeping the map point under (px, py) in place; the camera turns manual. */
  zoomAt(px, py, factor) {
    if (!this.camera || !this.transform) return;
    const world = this.toWorld(px, py);
    const logScale = Math.log(clamp(Math.exp(this.camera.logScale) * factor, MIN_SCALE, MAX_SCALE));
    const s = Math.exp(logScale);
    this.camera = { x: world.x - (px - this.w / 2) / s, y: world.y - (py - this.h / 2) / s, logScale };
    this.manual = true;
    this.updateTransform();
  }

  /** Move the camera by a distance in canvas px; manual. */
  panBy(dx, dy) {
    if (!this.camera) return;
    const s = Math.exp(this.camera.logScale);
    this.camera = { ...this.camera, x: this.camera.x + dx / s, y: this.camera.y + dy / s };
    this.manual = true;
    this.updateTransform();
  }

  /** Put a map point at the centre of the canvas at the current zoom; manual. */
  centreOn(x, y) {
    if (!this.camera) return;
    this.camera = { ...this.camera, x, y };
    this.manual = true;
    this.updateTransform();
  }

  updateTransform() {
    const s = Math.exp(this.camera.logScale);
    this.transform = { s, ox: this.w / 2 - this.camera.x * s, oy: this.h / 2 - this.camera.y * s };
  }

  /** Where every unit is drawn this animation frame: blended positions (cell centres). */
  positions(scene) {
    const cur = scene.cur.state;
    const prev = scene.prev && scene.prev.state;
    const a = scene.alpha;
    const n = cur.x.length;
    const xs = new Float64Array(n);
    const ys = new Float64Array(n);
    for (let i = 0; i < n; i += 1) {
      let x = cur.x[i];
      let y = cur.y[i];
      if (prev && a < 1 && prev.x.length === n) {
        const px = prev.x[i];
        const py = prev.y[i];
        // Blend single steps only; anything larger is a jump (a seek, skipped frames).
        if (Math.abs(x - px) <= 2 && Math.abs(y - py) <= 2) {
          x = px + (x - px) * a;
          y = py + (y - py) * a;
        }
      }
      xs[i] = x + 0.5;
      ys[i] = y + 0.5;
    }
    return { xs, ys };
  }

  /** The world box the camera wants: the living units with a margin, or the whole map. */
  targetBox(scene, pos, w, h) {
    const { width, height } = this.model;
    if (!scene.options.fit) return { x0: 0, y0: 0, x1: width, y1: height };
    const hp = scene.cur.state.hp;
    let x0 = Infinity; let y0 = Infinity; let x1 = -Infinity; let y1 = -Infinity;
    for (let i = 0; i < pos.xs.length; i += 1) {
      if (!(hp[i] > 0)) continue;
      x0 = Math.min(x0, pos.xs[i]); x1 = Math.max(x1, pos.xs[i]);
      y0 = Math.min(y0, pos.ys[i]); y1 = Math.max(y1, pos.ys[i]);
    }
    if (!Number.isFinite(x0)) {
      for (let i = 0; i < pos.xs.length; i += 1) {
        x0 = Math.min(x0, pos.xs[i]); x1 = Math.max(x1, pos.xs[i]);
        y0 = Math.min(y0, pos.ys[i]); y1 = Math.max(y1, pos.ys[i]);
      }
    }
    if (!Number.isFinite(x0)) return { x0: 0, y0: 0, x1: width, y1: height };
    x0 -= FIT_MARGIN_CELLS; y0 -= FIT_MARGIN_CELLS; x1 += FIT_MARGIN_CELLS; y1 += FIT_MARGIN_CELLS;
    // A minimum span keeps a lone survivor from filling the screen; keep the window's aspect.
    const aspect = w / Math.max(1, h);
    let bw = Math.max(x1 - x0, FIT_MIN_SPAN * Math.max(1, aspect));
    let bh = Math.max(y1 - y0, FIT_MIN_SPAN / Math.min(1, aspect));
    const cx = (x0 + x1) / 2;
    const cy = (y0 + y1) / 2;
    bw = Math.min(bw, Math.max(width, height) * 1.1);
    bh = Math.min(bh, Math.max(width, height) * 1.1);
    return { x0: cx - bw / 2, y0: cy - bh / 2, x1: cx + bw / 2, y1: cy + bh / 2 };
  }

  updateCamera(box, w, h, dt, snap) {
    if (this.camera && this.manual && !snap) return;
    const scale = Math.min(w / (box.x1 - box.x0), h / (box.y1 - box.y0));
    const target = { x: (box.x0 + box.x1) / 2, y: (box.y0 + box.y1) / 2, logScale: Math.log(Math.max(scale, 1e-6)) };
    if (!this.camera || snap) {
      this.camera = target;
      return;
    }
    const k = 1 - Math.exp(-Math.max(0, dt) / CAMERA_TIME_CONSTANT_S);
    this.camera.x += (target.x - this.camera.x) * k;
    this.camera.y += (target.y - this.camera.y) * k;
    this.camera.logScale += (target.logScale - this.camera.logScale) * k;
  }

  draw(ctx, w, h, scene, dt) {
    const model = this.model;
    const pos = this.positions(scene);
    const play = scene.play || null;
    if (scene.options.fit) this.manual = false;
    // While the player drags a selection box the camera holds still under it.
    const hold = play && play.holdCamera;
    if (!hold || !this.camera) this.updateCamera(this.targetBox(scene, pos, w, h), w, h, dt, scene.snapCamera);
    this.w = w;
    this.h = h;
    this.updateTransform();
    const { s, ox, oy } = this.transform;
    const sx = (x) => ox + x * s;
    const sy = (y) => oy + y * s;
    const state = scene.cur.state;
    const n = state.x.length;

    ctx.fillStyle = '#0b0e13';
    ctx.fillRect(0, 0, w, h);
    this.drawMap(ctx, w, h, s, sx, sy);

    const radius = (u) => clamp(0.55 * s, 4.5, 13) * (u && u.isSuper ? 1.3 : 1);

    // Range circles: all units (option) or the selected one.
    ctx.lineWidth = 1;
    for (let i = 0; i < n; i += 1) {
      if (!(state.hp[i] > 0)) continue;
      const show = scene.options.ranges || i === scene.selected;
      if (!show) continue;
      const u = model.units[i];
      ctx.strokeStyle = i === scene.selected ? 'rgba(255,255,255,0.55)' : TEAM_COLORS_DIM[u.team];
      ctx.setLineDash(i === scene.selected ? [4, 4] : []);
      ctx.beginPath();
      ctx.arc(sx(pos.xs[i]), sy(pos.ys[i]), (u.range || 0) * s, 0, Math.PI * 2);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    const selection = play && play.selection;
    const groupOf = (play && play.groupOf) || null;

    // The dead: a faint cross where each lies, and a bright fading one for a fresh death.
    const fresh = new Map();
    for (const { tick, events } of scene.recent) {
      for (const e of events) {
        if (e.type === 'death') fresh.set(e.unit, e.tick ?? tick);
      }
    }
    for (let i = 0; i < n; i += 1) {
      if (state.hp[i] > 0) continue;
      const u = model.units[i];
      const r = radius(u);
      const x = sx(pos.xs[i]);
      const y = sy(pos.ys[i]);
      const diedAt = fresh.get(i);
      const age = diedAt === undefined ? Infinity : scene.tick - diedAt;
      if (age < DEATH_FADE_TICKS) {
        const f = 1 - age / DEATH_FADE_TICKS;
        const rgb = u.team === 0 ? '120,185,255' : '255,130,120';
        cross(ctx, x, y, r * (0.9 + 0.6 * f), `rgba(${rgb},${0.35 + 0.65 * f})`, 1.5 + 1.5 * f);
        ctx.strokeStyle = `rgba(255,225,150,${0.7 * f})`;
        ctx.lineWidth = 1.5;
        ctx.beginPath();
        ctx.arc(x, y, r * (1 + 1.2 * (1 - f)), 0, Math.PI * 2);
        ctx.stroke();
      } else {
        cross(ctx, x, y, r * 0.8, u.team === 0 ? 'rgba(77,163,255,0.35)' : 'rgba(255,94,91,0.35)', 1.5);
      }
    }

    // Shots: a line from shooter to target on the tick they are fired (fainter a tick later).
    for (const { tick, events } of scene.recent) {
      const age = scene.tick - tick;
      if (age >= SHOT_TRAIL_TICKS) continue;
      const alpha = age === 0 ? 0.95 : 0.3;
      for (const e of events) {
        if (e.type !== 'shot' || e.target === undefined) continue;
        if (e.unit >= n || e.target >= n) continue;
        const x0 = sx(pos.xs[e.unit]); const y0 = sy(pos.ys[e.unit]);
        const x1 = sx(pos.xs[e.target]); const y1 = sy(pos.ys[e.target]);
        ctx.strokeStyle = e.team === 0 ? `rgba(140,200,255,${alpha})` : `rgba(255,150,140,${alpha})`;
        ctx.lineWidth = age === 0 ? 2 : 1;
        ctx.beginPath();
        ctx.moveTo(x0, y0);
        ctx.lineTo(x1, y1);
        ctx.stroke();
        if (age === 0) {
          ctx.fillStyle = 'rgba(255,240,180,0.9)';
          ctx.beginPath();
          ctx.arc(x1, y1, Math.max(1.5, radius(model.units[e.target]) * 0.45), 0, Math.PI * 2);
          ctx.fill();
        }
      }
    }

    // The living.
    let drawn = 0;
    const hits = [];
    const showIds = s >= 11;
    for (let i = 0; i < n; i += 1) {
      const hp = state.hp[i];
      if (!(hp > 0)) continue;
      const u = model.units[i];
      const r = radius(u);
      const x = sx(pos.xs[i]);
      const y = sy(pos.ys[i]);
      hits.push({ id: i, x, y, r });
      if (x < -r || y < -r || x > w + r || y > h + r) continue;
      drawn += 1;
      if (selection && selection.has(i)) {
        // The selection circle, under the unit (RTS convention).
        ctx.fillStyle = 'rgba(109,255,138,0.18)';
        ctx.strokeStyle = SELECTED_COLOR;
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.arc(x, y, r + (u.isSuper ? 5 : 3.5), 0, Math.PI * 2);
        ctx.fill();
        ctx.stroke();
      }
      ctx.fillStyle = TEAM_COLORS[u.team];
      ctx.beginPath();
      ctx.arc(x, y, r, 0, Math.PI * 2);
      ctx.fill();
      ctx.lineWidth = 1;
      ctx.strokeStyle = 'rgba(0,0,0,0.6)';
      ctx.stroke();
      if (u.isSuper) {
        ctx.strokeStyle = '#f4f1de';
        ctx.lineWidth = 1.6;
        ctx.beginPath();
        ctx.arc(x, y, r + 2.2, 0, Math.PI * 2);
        ctx.stroke();
      }
      if (i === scene.selected) {
        ctx.strokeStyle = '#ffffff';
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.arc(x, y, r + (u.isSuper ? 5 : 3.5), 0, Math.PI * 2);
        ctx.stroke();
      }
      // hp bar
      const frac = clamp(hp / (u.maxHp || hp), 0, 1);
      const bw = Math.max(10, 2 * r + 2);
      const bh = s >= 6 ? 3 : 2;
      const bx = x - bw / 2;
      const by = y - r - bh - (u.isSuper ? 4 : 2.5);
      ctx.fillStyle = 'rgba(0,0,0,0.7)';
      ctx.fillRect(bx - 0.5, by - 0.5, bw + 1, bh + 1);
      ctx.fillStyle = frac > 0.6 ? '#5fd068' : frac > 0.3 ? '#f2c14e' : '#f25f4c';
      ctx.fillRect(bx, by, bw * frac, bh);
      if (showIds) {
        ctx.fillStyle = '#0b0e13';
        ctx.font = `600 ${Math.round(r * 0.95)}px system-ui, sans-serif`;
        ctx.textAlign = 'center';
        ctx.textBaseline = 'middle';
        ctx.fillText(String(i), x, y + 0.5);
      }
      const group = groupOf && groupOf.get(i);
      if (group && s >= 4) {
        ctx.font = '700 10px system-ui, sans-serif';
        ctx.textAlign = 'left';
        ctx.textBaseline = 'middle';
        ctx.fillStyle = 'rgba(0,0,0,0.75)';
        ctx.fillText(String(group), x + r + 2.5, y + r * 0.6 + 0.5);
        ctx.fillStyle = selection && selection.has(i) ? SELECTED_COLOR : '#d9dee6';
        ctx.fillText(String(group), x + r + 2, y + r * 0.6);
      }
    }

    if (play) this.drawOrders(ctx, s, sx, sy, pos, state, play);

    this.minimap = null;
    if (scene.options.fit || this.manual) this.drawMinimap(ctx, w, h, s, pos, state);
    return { unitsDrawn: drawn, hits, transform: { ...this.transform } };
  }

  /** Fresh order markers (a ring closing on the move target, a red one on the attacked unit)
   * and the selection box being dragged. */
  drawOrders(ctx, s, sx, sy, pos, state, play) {
    const now = performance.now();
    for (const m of play.markers || []) {
      const age = (now - m.at) / MARKER_MS;
      if (age < 0 || age >= 1) continue;
      const fade = 1 - age;
      let x; let y; let color;
      if (m.kind === 'attack') {
        if (!(state.hp[m.target] > 0)) continue;
        x = sx(pos.xs[m.target]);
        y = sy(pos.ys[m.target]);
        color = `rgba(255,90,80,${fade})`;
      } else {
        x = sx(m.x + 0.5);
        y = sy(m.y + 0.5);
        color = `rgba(109,255,138,${fade})`;
      }
      const r = clamp(0.9 * s, 6, 18) * (0.5 + 1.1 * fade);
      ctx.strokeStyle = color;
      ctx.lineWidth = 2;
      ctx.beginPath();
      ctx.arc(x, y, r, 0, Math.PI * 2);
      ctx.stroke();
      if (m.kind !== 'attack') {
        const c = clamp(0.4 * s, 3, 7);
        ctx.beginPath();
        ctx.moveTo(x - c, y); ctx.lineTo(x + c, y);
        ctx.moveTo(x, y - c); ctx.lineTo(x, y + c);
        ctx.stroke();
      }
    }
    const box = play.dragBox;
    if (box) {
      const x = Math.min(box.x0, box.x1); const y = Math.min(box.y0, box.y1);
      const bw = Math.abs(box.x1 - box.x0); const bh = Math.abs(box.y1 - box.y0);
      ctx.fillStyle = 'rgba(109,255,138,0.08)';
      ctx.fillRect(x, y, bw, bh);
      ctx.strokeStyle = 'rgba(109,255,138,0.9)';
      ctx.lineWidth = 1;
      ctx.strokeRect(Math.round(x) + 0.5, Math.round(y) + 0.5, Math.round(bw), Math.round(bh));
    }
  }

  drawMap(ctx, w, h, s, sx, sy) {
    const { width, height } = this.model;
    const x0 = sx(0); const y0 = sy(0); const x1 = sx(width); const y1 = sy(height);
    ctx.fillStyle = '#141a22';
    ctx.fillRect(x0, y0, x1 - x0, y1 - y0);
    // Grid lines: every 10 cells when they are far enough apart, else every 40.
    const step = s * 10 >= 14 ? 10 : 40;
    ctx.lineWidth = 1;
    for (let g = step; g < Math.max(width, height); g += step) {
      const major = g % 40 === 0;
      ctx.strokeStyle = major ? 'rgba(255,255,255,0.07)' : 'rgba(255,255,255,0.035)';
      ctx.beginPath();
      if (g < width) {
        const x = Math.round(sx(g)) + 0.5;
        if (x >= 0 && x <= w) { ctx.moveTo(x, Math.max(0, y0)); ctx.lineTo(x, Math.min(h, y1)); }
      }
      if (g < height) {
        const y = Math.round(sy(g)) + 0.5;
        if (y >= 0 && y <= h) { ctx.moveTo(Math.max(0, x0), y); ctx.lineTo(Math.min(w, x1), y); }
      }
      ctx.stroke();
    }
    ctx.strokeStyle = 'rgba(255,255,255,0.25)';
    ctx.lineWidth = 1.5;
    ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
  }

  drawMinimap(ctx, w, h, s, pos, state) {
    const { width, height } = this.model;
    const view = { x0: this.camera.x - w / 2 / s, y0: this.camera.y - h / 2 / s, x1: this.camera.x + w / 2 / s, y1: this.camera.y + h / 2 / s };
    if (view.x0 <= 0 && view.y0 <= 0 && view.x1 >= width && view.y1 >= height) return;
    const size = clamp(Math.min(w, h) * 0.16, 70, 130);
    const mw = size * Math.min(1, width / height);
    const mh = size * Math.min(1, height / width);
    const mx = w - mw - 12;
    const my = h - mh - 12;
    const k = mw / width;
    this.minimap = { x: mx, y: my, w: mw, h: mh, k };
    ctx.fillStyle = 'rgba(10,13,18,0.85)';
    ctx.fillRect(mx - 1, my - 1, mw + 2, mh + 2);
    ctx.strokeStyle = 'rgba(255,255,255,0.3)';
    ctx.lineWidth = 1;
    ctx.strokeRect(mx - 0.5, my - 0.5, mw + 1, mh + 1);
    for (let i = 0; i < pos.xs.length; i += 1) {
      if (!(state.hp[i] > 0)) continue;
      ctx.fillStyle = TEAM_COLORS[this.model.units[i].team];
      ctx.fillRect(mx + pos.xs[i] * k - 1, my + pos.ys[i] * k - 1, 2, 2);
    }
    ctx.save();
    ctx.beginPath();
    ctx.rect(mx, my, mw, mh);
    ctx.clip();
    ctx.strokeStyle = 'rgba(255,255,255,0.8)';
    ctx.strokeRect(mx + view.x0 * k, my + view.y0 * k, (view.x1 - view.x0) * k, (view.y1 - view.y0) * k);
    ctx.restore();
  }
}

function cross(ctx, x, y, r, color, width) {
  ctx.strokeStyle = color;
  ctx.lineWidth = width;
  ctx.beginPath();
  ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r);
  ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r);
  ctx.stroke();
}
