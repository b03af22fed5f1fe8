// Shared helpers of the lobby and the view: colours, names, URLs, the game model of a header.

export const TEAM_COLORS = ['#4da3ff', '#ff5e5b'];
export const TEAM_COLORS_DIM = ['rgba(77,163,255,0.28)', 'rgba(255,94,91,0.28)'];
export const TEAM_NAMES = ['blue', 'red'];
export const DEFAULT_TICKS_PER_SECOND = 10;

/** The websocket URL of a path on this page's host (wss:// under https). */
export function wsUrl(path) {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${proto}//${location.host}${path}`;
}

/** GET a JSON document; throws an Error naming the status on failure. */
export async function fetchJSON(url, options) {
  const response = await fetch(url, options);
  if (!response.ok) {
    let detail = '';
    try {
      const body = await response.json();
      detail = body.error || body.message || '';
    } catch (_) { /* not JSON */ }
    throw new Error(`${url}: HTTP ${response.status}${detail ? ` (${detail})` : ''}`);
  }
  return response.json();
}

/** A tiny element builder: el('a', {href: '/x', class: 'y'}, 'text', child). */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key === 'class') node.className = value;
    else if (key === 'dataset') Object.assign(node.dataset, value);
    else if (key.startsWith('on') && typeof value === 'function') node.addEventListener(key.slice(2), value);
    else node.setAttribute(key, value === true ? '' : String(value));
  }
  for (const child of children.flat(Infinity)) {
    if (child === undefined || child === null || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}

/** A team's display name: its colour, then the spec string. */
export function teamLabel(team, specs) {
  const spec = specs && specs[team];
  return spec ? `${TEAM_NAMES[team]} (${spec})` : TEAM_NAMES[team];
}

/** A score pair as text ("3 – 1"); '' when unknown. */
export function scoreText(score) {
  if (!Array.isArray(score) || score.length !== 2) return '';
  return `${score[0]} – ${score[1]}`;
}

/** The winner of a result or summary in words. */
export function winnerText(winner) {
  if (winner === 0 || winner === 1) return `${TEAM_NAMES[winner]} wins`;
  if (winner === null) return 'draw';
  return '';
}

/** The game kit's client model for a header the server sent none with: the game-neutral one. */
function neutralKit(header) {
  const units = (header.unit_teams || []).map((team, id) => ({ id, team, kind: 'unit', index: id }));
  return { controls: null, view: null, team_notes: ['', ''], unit_name: '{kind} {id} ({team})', units, events: {} };
}

/**
 * The facts of a match fixed by its header and its game kit's client model (`kit`, which the
 * server sends beside the header: arena/games/kit.py): the units, the field, the rate, the style
 * of controls and drawing, the event rules.
 */
export function buildModel(header, kit) {
  const config = header.config || {};
  const model = kit && Array.isArray(kit.units) ? kit : neutralKit(header);
  const units = model.units.map((u) => ({
    id: u.id,
    team: u.team,
    kind: u.kind || 'player',
    index: u.index ?? u.id,
    maxHp: u.max_hp,
    range: u.range,
    damage: u.damage,
    reload: u.reload,
    isSuper: Boolean(u.is_super),
  }));
  const tps = Number(header.ticks_per_second) > 0 ? Number(header.ticks_per_second) : DEFAULT_TICKS_PER_SECOND;
  return {
    game: header.game,
    header,
    kit: model,
    controls: model.controls ?? null,
    view: model.view ?? null,
    teamNotes: model.team_notes || ['', ''],
    hasHp: units.length > 0 && units.every((u) => u.maxHp !== undefined),
    config,
    units,
    width: config.width || 1,
    height: config.height || 1,
    maxTicks: config.max_ticks || null,
    tps,
    teams: header.teams || ['', ''],
  };
}

/** A unit in words, by the kit's template: "marine 4 (blue)", "super marine 12 (red)", "blue 2". */
export function unitName(model, id) {
  const unit = model.units[id];
  if (!unit) return `unit ${id ?? '?'}`;
  const fields = { kind: unit.kind.replace(/_/g, ' '), id, index: unit.index, team: TEAM_NAMES[unit.team] ?? `team ${unit.team}` };
  return (model.kit.unit_name || '{kind} {id} ({team})').replace(/\{(kind|id|index|team)\}/g, (_, k) => String(fields[k]));
}

/** The scale and offsets that fit a box of cells, centred, into a w x h canvas: canvas px = o + cell * s. */
export function fitLayout(w, h, box) {
  const s = Math.min(w / (box.x1 - box.x0), h / (box.y1 - box.y0));
  const ox = w / 2 - ((box.x0 + box.x1) / 2) * s;
  const oy = h / 2 - ((box.y0 + box.y1) / 2) * s;
  return { s, sx: (x) => ox + x * s, sy: (y) => oy + y * s };
}

/** Team 0's probability as the frames carry it, or null when it is absent or not one. */
export function probability(value) {
  return typeof value === 'number' && Number.isFinite(value) && value >= 0 && value <= 1 ? value : null;
}

export function clamp(v, lo, hi) {
  return v < lo ? lo : v > hi ? hi : v;
}

/**
 * The thin lines between a grid's cells and its border (`sx`, `sy`: cell coordinates to pixels,
 * `s`: a cell's size in pixels), shared by the drawings of cell-grid games.
 */
export function strokeCellGrid(ctx, sx, sy, width, height, s, lineColor, borderColor) {
  ctx.strokeStyle = lineColor;
  ctx.lineWidth = 1;
  ctx.beginPath();
  for (let x = 1; x < width; x += 1) { ctx.moveTo(Math.round(sx(x)) + 0.5, sy(0)); ctx.lineTo(Math.round(sx(x)) + 0.5, sy(height)); }
  for (let y = 1; y < height; y += 1) { ctx.moveTo(sx(0), Math.round(sy(y)) + 0.5); ctx.lineTo(sx(width), Math.round(sy(y)) + 0.5); }
  ctx.stroke();
  ctx.strokeStyle = borderColor;
  ctx.lineWidth = 2;
  ctx.strokeRect(sx(0), sy(0), width * s, height * s);
}
