// Drawing the grid soccer: the field, goal mouths, players with their ids, the ball, passes,
// shots as arrows, a goal flash; for a player also the controlled player's marker and the pass
// keys (1..N) of its team.  Same calling convention as draw_rts.js.

import { TEAM_COLORS, clamp, fitLayout, strokeCellGrid } from './common.js';

const TRAIL_TICKS = 3;
const GOAL_FLASH_TICKS = 15;
const CONTROLLED_COLOR = '#9dff6a';

export class SoccerRenderer {
  constructor(model) {
    this.model = model;
    const c = model.config;
    const height = c.height || 1;
    const goalWidth = Math.min(c.goal_width || 1, height);
    const first = Math.floor((height - goalWidth) / 2);
    this.goalRows = [first, first + goalWidth - 1];
  }

  layout(w, h) {
    const { width, height } = this.model;
    return fitLayout(w, h, { x0: -1.6, y0: -0.7, x1: width + 1.6, y1: height + 0.7 });
  }

  positions(scene) {
    const cur = scene.cur.state;
    const prev = scene.prev && scene.prev.state;
    const jump = (scene.cur.events || []).some((e) => e.type === 'kickoff');
    const a = jump ? 1 : scene.alpha;
    const n = cur.x.length;
    const xs = new Float64Array(n);
    const ys = new Float64Array(n);
    for (let i = 0; i < n; i += 1) {
      let x = cur.x[i];
      let y = cur.y[i];
      if (prev && a < 1 && prev.x.length === n && Math.abs(x - prev.x[i]) + Math.abs(y - prev.y[i]) <= 2) {
        x = prev.x[i] + (x - prev.x[i]) * a;
        y = prev.y[i] + (y - prev.y[i]) * a;
      }
      xs[i] = x + 0.5;
      ys[i] = y + 0.5;
    }
    return { xs, ys, a };
  }

  draw(ctx, w, h, scene) {
    const model = this.model;
    const { width, height } = model;
    const { s, sx, sy } = this.layout(w, h);
    const state = scene.cur.state;
    const pos = this.positions(scene);
    const n = state.x.length;
    const [g0, g1] = this.goalRows;

    ctx.fillStyle = '#0b0e13';
    ctx.fillRect(0, 0, w, h);

    // The pitch: striped columns, the cell grid, the halfway line and the centre circle.
    for (let x = 0; x < width; x += 1) {
      ctx.fillStyle = (Math.floor(x / 2) % 2) ? '#173a26' : '#1a4029';
      ctx.fillRect(sx(x), sy(0), s + 0.5, height * s);
    }
    strokeCellGrid(ctx, sx, sy, width, height, s, 'rgba(255,255,255,0.07)', 'rgba(255,255,255,0.55)');
    ctx.beginPath();
    ctx.moveTo(sx(width / 2), sy(0));
    ctx.lineTo(sx(width / 2), sy(height));
    ctx.stroke();
    ctx.beginPath();
    ctx.arc(sx(width / 2), sy(height / 2), Math.min(height / 4, width / 6) * s, 0, Math.PI * 2);
    ctx.stroke();

    // Goal flash (drawn under the goal frames and players).
    let flash = null;
    for (const { tick, events } of scene.recent) {
      for (const e of events) {
        if (e.type === 'goal') flash = { team: e.team, age: scene.tick - (e.tick ?? tick), unit: e.unit };
      }
    }
    const flashing = flash && flash.age < GOAL_FLASH_TICKS;
    const fade = flashing ? 1 - flash.age / GOAL_FLASH_TICKS : 0;

    // Goal mouths: west is team 0's (it attacks east), east is team 1's.
    for (const [side, defender] of [[-1, 0], [1, 1]]) {
      const gx = side < 0 ? sx(-0.9) : sx(width);
      const gy = sy(g0);
      const gw = 0.9 * s;
      const gh = (g1 - g0 + 1) * s;
      const hit = flashing && flash.team !== defender;
      ctx.fillStyle = hit ? `rgba(255,220,90,${0.25 + 0.6 * fade})` : 'rgba(255,255,255,0.08)';
      ctx.fillRect(gx, gy, gw, gh);
      // Net hatching.
      ctx.strokeStyle = 'rgba(255,255,255,0.15)';
      ctx.lineWidth = 1;
      ctx.beginPath();
      for (let k = 1; k < (g1 - g0 + 1) * 3; k += 1) {
        ctx.moveTo(gx, gy + (k * s) / 3);
        ctx.lineTo(gx + gw, gy + (k * s) / 3);
      }
      ctx.stroke();
      ctx.strokeStyle = TEAM_COLORS[defender];
      ctx.lineWidth = 3;
      ctx.beginPath();
      const lineX = side < 0 ? gx + gw : gx;
      const backX = side < 0 ? gx : gx + gw;
      ctx.moveTo(lineX, gy);
      ctx.lineTo(backX, gy);
      ctx.lineTo(backX, gy + gh);
      ctx.lineTo(lineX, gy + gh);
      ctx.stroke();
    }

    // Ball actions of the last ticks: between the players as drawn, except across a kick-off
    // (everyone jumps to the formation), where the positions at the start of the tick tell.
    const kickoff = (scene.cur.events || []).some((e) => e.type === 'kickoff');
    const prevState = scene.prev ? scene.prev.state : state;
    const start = kickoff
      ? (id) => [sx((prevState.x[id] ?? state.x[id]) + 0.5), sy((prevState.y[id] ?? state.y[id]) + 0.5)]
      : (id) => [sx(pos.xs[id]), sy(pos.ys[id])];
    for (const { tick, events } of scene.recent) {
      const age = scene.tick - tick;
      if (age >= TRAIL_TICKS) continue;
      const alpha = age === 0 ? 0.95 : 0.35 / age;
      for (const e of events) {
        if (e.unit === undefined || e.unit >= n) continue;
        const color = e.team === 0 ? `rgba(150,205,255,${alpha})` : `rgba(255,175,165,${alpha})`;
        if (e.type === 'pass' || e.type === 'interception') {
          const [x0, y0] = start(e.unit);
          const to = e.type === 'pass' ? e.to : e.by;
          const [x1, y1] = start(to);
          arrow(ctx, x0, y0, x1, y1, color, 2, s * 0.25, [6, 4]);
          if (e.type === 'interception') xMark(ctx, x1, y1, s * 0.22, `rgba(255,230,120,${alpha})`);
        } else if (e.type === 'shot') {
          const [x0, y0] = start(e.unit);
          let x1; let y1 = y0;
          if (e.result === 'blocked' && e.by !== undefined && e.by !== null) {
            [x1, y1] = start(e.by);
          } else {
            x1 = e.team === 0 ? sx(width + (e.result === 'goal' ? 0.6 : 0)) : sx(e.result === 'goal' ? -0.6 : 0);
          }
          const shotColor = e.result === 'goal' ? `rgba(255,220,90,${alpha})` : color;
          arrow(ctx, x0, y0, x1, y1, shotColor, 3.5, s * 0.35, e.result === 'out_of_range' ? [4, 4] : []);
          if (e.result !== 'goal') {
            label(ctx, e.result.replace(/_/g, ' '), x1, y1 - s * 0.45, alpha);
          }
        } else if ((e.type === 'tackle' || e.type === 'steal') && age === 0) {
          const target = e.type === 'tackle' ? e.target : e.from;
          if (target === undefined || target >= n) continue;
          const [x1, y1] = start(target);
          burst(ctx, x1, y1, s * 0.5, `rgba(255,230,120,${alpha})`);
        }
      }
    }

    // Players.
    let drawn = 0;
    const hits = [];
    const r = clamp(s * 0.36, 5, 40);
    const play = scene.play || null;
    for (let i = 0; i < n; i += 1) {
      const u = model.units[i];
      const x = sx(pos.xs[i]);
      const y = sy(pos.ys[i]);
      hits.push({ id: i, x, y, r });
      drawn += 1;
      ctx.fillStyle = TEAM_COLORS[u.team];
      ctx.beginPath();
      ctx.arc(x, y, r, 0, Math.PI * 2);
      ctx.fill();
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = 'rgba(0,0,0,0.55)';
      ctx.stroke();
      if (i === state.ball_holder) {
        ctx.strokeStyle = 'rgba(255,255,255,0.85)';
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.arc(x, y, r + 3, 0, Math.PI * 2);
        ctx.stroke();
      }
      if (i === scene.selected) {
        ctx.strokeStyle = '#ffe066';
        ctx.lineWidth = 2.5;
        ctx.setLineDash([5, 4]);
        ctx.beginPath();
        ctx.arc(x, y, r + 7, 0, Math.PI * 2);
        ctx.stroke();
        ctx.setLineDash([]);
      }
      ctx.fillStyle = '#0b0e13';
      ctx.font = `700 ${Math.round(r * 0.95)}px system-ui, sans-serif`;
      ctx.textAlign = 'center';
      ctx.textBaseline = 'middle';
      ctx.fillText(String(i), x, y + 1);
      if (play && u.team === play.seat) {
        if (i === play.controlled) {
          ctx.strokeStyle = CONTROLLED_COLOR;
          ctx.lineWidth = 3;
          ctx.beginPath();
          ctx.arc(x, y, r + 5.5, 0, Math.PI * 2);
          ctx.stroke();
          // A pointer above the head.
          const t = clamp(r * 0.45, 5, 14);
          const top = y - r - 9;
          ctx.fillStyle = CONTROLLED_COLOR;
          ctx.beginPath();
          ctx.moveTo(x, top);
          ctx.lineTo(x - t, top - t * 1.3);
          ctx.lineTo(x + t, top - t * 1.3);
          ctx.closePath();
          ctx.fill();
        }
        // On the side away from where the ball sits (ahead of the carrier, toward its goal).
        const side = u.team === 0 ? -1 : 1;
        keycap(ctx, String(u.index + 1), x + side * r * 0.8, y + r * 0.8, clamp(r * 0.55, 9, 18), i === play.controlled);
      }
    }

    // The ball: at its holder, gliding from the previous holder on a pass.
    const holder = state.ball_holder;
    if (holder !== undefined && holder !== null && holder < n) {
      const side = model.units[holder].team === 0 ? 1 : -1;
      let bx = pos.xs[holder] + side * 0.3;
      let by = pos.ys[holder] + 0.25;
      const prevHolder = scene.prev && scene.prev.state.ball_holder;
      if (scene.prev && pos.a < 1 && prevHolder !== undefined && prevHolder !== holder && prevHolder < n) {
        const pside = model.units[prevHolder].team === 0 ? 1 : -1;
        const px = scene.prev.state.x[prevHolder] + 0.5 + pside * 0.3;
        const py = scene.prev.state.y[prevHolder] + 0.75;
        bx = px + (bx - px) * pos.a;
        by = py + (by - py) * pos.a;
      }
      const br = clamp(s * 0.15, 3, 14);
      ctx.fillStyle = '#ffffff';
      ctx.strokeStyle = '#111';
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.arc(sx(bx), sy(by), br, 0, Math.PI * 2);
      ctx.fill();
      ctx.stroke();
    }

    if (flashing) {
      ctx.fillStyle = flash.team === 0 ? `rgba(77,163,255,${0.18 * fade})` : `rgba(255,94,91,${0.18 * fade})`;
      ctx.fillRect(0, 0, w, h);
      ctx.save();
      ctx.globalAlpha = fade;
      ctx.font = `800 ${Math.round(clamp(h * 0.16, 28, 120))}px system-ui, sans-serif`;
      ctx.textAlign = 'center';
      ctx.textBaseline = 'middle';
      ctx.lineWidth = 6;
      ctx.strokeStyle = 'rgba(0,0,0,0.6)';
      ctx.strokeText('GOAL!', w / 2, h * 0.2);
      ctx.fillStyle = TEAM_COLORS[flash.team] || '#fff';
      ctx.fillText('GOAL!', w / 2, h * 0.2);
      ctx.restore();
    }
    return { unitsDrawn: drawn, hits };
  }
}

function arrow(ctx, x0, y0, x1, y1, color, width, head, dash) {
  const dx = x1 - x0;
  const dy = y1 - y0;
  const len = Math.hypot(dx, dy);
  if (len < 1) return;
  const ux = dx / len;
  const uy = dy / len;
  head = Math.max(6, Math.min(head, len * 0.5));
  ctx.strokeStyle = color;
  ctx.fillStyle = color;
  ctx.lineWidth = width;
  ctx.setLineDash(dash || []);
  ctx.beginPath();
  ctx.moveTo(x0, y0);
  ctx.lineTo(x1 - ux * head * 0.8, y1 - uy * head * 0.8);
  ctx.stroke();
  ctx.setLineDash([]);
  ctx.beginPath();
  ctx.moveTo(x1, y1);
  ctx.lineTo(x1 - ux * head - uy * head * 0.55, y1 - uy * head + ux * head * 0.55);
  ctx.lineTo(x1 - ux * head + uy * head * 0.55, y1 - uy * head - ux * head * 0.55);
  ctx.closePath();
  ctx.fill();
}

/** The pass key of a player: a small key cap at its lower right. */
function keycap(ctx, text, x, y, size, bright) {
  const w = size * 1.15;
  const h = size * 1.15;
  const x0 = x - w / 2;
  const y0 = y - h / 2 + size * 0.2;
  ctx.fillStyle = bright ? CONTROLLED_COLOR : '#f4f1de';
  ctx.strokeStyle = 'rgba(0,0,0,0.7)';
  ctx.lineWidth = 1.2;
  ctx.beginPath();
  if (ctx.roundRect) ctx.roundRect(x0, y0, w, h, size * 0.22);
  else ctx.rect(x0, y0, w, h);
  ctx.fill();
  ctx.stroke();
  ctx.fillStyle = '#0b0e13';
  ctx.font = `800 ${Math.round(size * 0.85)}px system-ui, sans-serif`;
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  ctx.fillText(text, x0 + w / 2, y0 + h / 2 + 0.5);
}

function xMark(ctx, x, y, r, color) {
  ctx.strokeStyle = color;
  ctx.lineWidth = 3;
  ctx.beginPath();
  ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r);
  ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r);
  ctx.stroke();
}

function burst(ctx, x, y, r, color) {
  ctx.strokeStyle = color;
  ctx.lineWidth = 2;
  ctx.beginPath();
  for (let k = 0; k < 8; k += 1) {
    const a = (k * Math.PI) / 4;
    ctx.moveTo(x + Math.cos(a) * r * 0.9, y + Math.sin(a) * r * 0.9);
    ctx.lineTo(x + Math.cos(a) * r * 1.4, y + Math.sin(a) * r * 1.4);
  }
  ctx.stroke();
}

function label(ctx, text, x, y, alpha) {
  ctx.font = '600 12px system-ui, sans-serif';
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  ctx.fillStyle = `rgba(255,255,255,${alpha})`;
  ctx.fillText(text, x, y);
}
