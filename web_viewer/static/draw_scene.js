// The generic drawing: a game kit's scene description (arena/games/kit.py, "Scenes"), for a game
// this viewer has no drawing of its own for.  A grid of cells on the ground colour, the kit's
// fixed rects with their labels, and each unit as a disc in its team's colour with its number,
// at the cell its state lists name (blended between frames); a unit that is out is a faint ring
// with a cross, and marked units (a ball's holder) get a white ring.  Same calling convention as
// draw_rts.js; the pygame client's `draw_scene` draws the same.

import { TEAM_COLORS, clamp, fitLayout, strokeCellGrid } from './common.js';

const MARGIN_CELLS = 0.6;
const SELECTED_COLOR = '#ffe066';

export class SceneRenderer {
  constructor(model) {
    this.model = model;
    const scene = model.kit.scene;
    if (!scene || !scene.units) throw new Error(`the kit of ${JSON.stringify(model.game)} has no scene to draw`);
    this.scene = scene;
    this.width = Math.max(1, Number(scene.width) || 1);
    this.height = Math.max(1, Number(scene.height) || 1);
  }

  layout(w, h) {
    return fitLayout(w, h, { x0: -MARGIN_CELLS, y0: -MARGIN_CELLS, x1: this.width + MARGIN_CELLS, y1: this.height + MARGIN_CELLS });
  }

  /** Cell centres of every unit, blended from the previous frame (a jump of more than a cell snaps). */
  positions(frame) {
    const fields = this.scene.units;
    const cur = frame.cur.state;
    const prev = frame.prev && frame.prev.state;
    const xs = cur[fields.x] || [];
    const ys = cur[fields.y] || [];
    const px = prev && prev[fields.x];
    const py = prev && prev[fields.y];
    const a = frame.alpha;
    return xs.map((x, i) => {
      let cx = x;
      let cy = ys[i];
      if (px && py && a < 1 && px.length === xs.length && Math.abs(x - px[i]) + Math.abs(cy - py[i]) <= 1) {
        cx = px[i] + (x - px[i]) * a;
        cy = py[i] + (cy - py[i]) * a;
      }
      return [cx + 0.5, cy + 0.5];
    });
  }

  draw(ctx, w, h, frame) {
    const { width, height, scene, model } = this;
    const { s, sx, sy } = this.layout(w, h);
    const state = frame.cur.state;
    ctx.fillStyle = '#0b0e13';
    ctx.fillRect(0, 0, w, h);
    ctx.fillStyle = scene.ground || '#333';
    ctx.fillRect(sx(0), sy(0), width * s, height * s);

    for (const rect of scene.rects || []) {
      ctx.fillStyle = rect.color;
      ctx.fillRect(sx(rect.x), sy(rect.y), rect.w * s, rect.h * s);
    }
    strokeCellGrid(ctx, sx, sy, width, height, s, 'rgba(255,255,255,0.08)', 'rgba(255,255,255,0.45)');
    ctx.fillStyle = 'rgba(255,255,255,0.35)';
    ctx.font = `600 ${Math.round(clamp(s * 0.4, 10, 22))}px system-ui, sans-serif`;
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    for (const rect of scene.rects || []) {
      if (rect.label) ctx.fillText(rect.label, sx(rect.x + rect.w / 2), sy(rect.y + rect.h / 2));
    }

    const alive = scene.units.alive ? state[scene.units.alive] : null;
    const markerValue = scene.units.marker ? state[scene.units.marker] : null;
    const marked = new Set(Array.isArray(markerValue) ? markerValue : markerValue === null || markerValue === undefined ? [] : [markerValue]);
    const pos = this.positions(frame);
    const r = clamp(s * 0.36, 5, 40);
    const hits = [];
    pos.forEach(([cx, cy], i) => {
      const unit = model.units[i];
      const team = unit ? unit.team : 0;
      const x = sx(cx);
      const y = sy(cy);
      hits.push({ id: i, x, y, r });
      const out = alive && !alive[i];
      ctx.lineWidth = 1.5;
      if (out) {
        ctx.strokeStyle = TEAM_COLORS[team] || '#aaa';
        ctx.globalAlpha = 0.45;
        ctx.beginPath();
        ctx.arc(x, y, r * 0.8, 0, Math.PI * 2);
        ctx.moveTo(x - r * 0.5, y - r * 0.5); ctx.lineTo(x + r * 0.5, y + r * 0.5);
        ctx.moveTo(x + r * 0.5, y - r * 0.5); ctx.lineTo(x - r * 0.5, y + r * 0.5);
        ctx.stroke();
        ctx.globalAlpha = 1;
      } else {
        ctx.fillStyle = TEAM_COLORS[team] || '#aaa';
        ctx.strokeStyle = 'rgba(0,0,0,0.55)';
        ctx.beginPath();
        ctx.arc(x, y, r, 0, Math.PI * 2);
        ctx.fill();
        ctx.stroke();
        ctx.fillStyle = '#0b0e13';
        ctx.font = `700 ${Math.round(r * 0.95)}px system-ui, sans-serif`;
        ctx.fillText(String((unit ? unit.index : i) + 1), x, y + 1);
      }
      if (marked.has(i)) {
        ctx.strokeStyle = 'rgba(255,255,255,0.85)';
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.arc(x, y, r + 3, 0, Math.PI * 2);
        ctx.stroke();
      }
      if (i === frame.selected) {
        ctx.strokeStyle = SELECTED_COLOR;
        ctx.lineWidth = 2.5;
        ctx.setLineDash([5, 4]);
        ctx.beginPath();
        ctx.arc(x, y, r + 7, 0, Math.PI * 2);
        ctx.stroke();
        ctx.setLineDash([]);
      }
    });
    return { unitsDrawn: pos.length, hits };
  }
}
