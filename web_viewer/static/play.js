// Playing a seat in the browser: the controls of the RTS and of the soccer (docs/live-protocol.md,
// "Playing").  The view owns the canvas and the connection; a controls object turns mouse and key
// input into commands (`host.send`) and tells the renderer what to highlight (`scene()`).
//
// The host (the view) offers: model, send(command) -> bool, toast(text), frame() (the newest
// frame), hits (the glyphs of the last drawn frame, canvas px), renderer, inspect(id),
// setManualCamera().

import { TEAM_NAMES, clamp } from './common.js';

const MAX_UNITS_PER_ORDER = 64;
const DOUBLE_MS = 400;
const DRAG_PX = 4;
const MARKERS_KEPT = 8;

/** Held direction keys: arrows and WASD (physical positions). */
export const DIRECTION_KEYS = {
  ArrowUp: 'N', KeyW: 'N', ArrowRight: 'E', KeyD: 'E', ArrowDown: 'S', KeyS: 'S', ArrowLeft: 'W', KeyA: 'W',
};

/** The digit of a Digit1..9 / Numpad1..9 key, or null. */
function digitOf(e) {
  const m = /^(?:Digit|Numpad)([1-9])$/.exec(e.code || '');
  if (m) return Number(m[1]);
  return /^[1-9]$/.test(e.key) ? Number(e.key) : null;
}

const plainLetter = (e) => (!e.ctrlKey && !e.metaKey && !e.altKey && typeof e.key === 'string' && e.key.length === 1
  ? e.key.toLowerCase() : null);

/** The help lines of a style of controls (the game kit's `controls`): [[keys, what], ...]. */
export function controlsHelp(controls) {
  if (controls === 'orders') {
    return [
      ['drag', 'select marines in a box (Shift adds)'],
      ['click', 'select one (Shift toggles) · double-click: all on screen'],
      ['right-click', 'move there · on an enemy: attack it'],
      ['A', 'select all your marines'],
      ['H / S', 'hold (fire at will) / stop'],
      ['Ctrl+1…9', 'make a group · Shift+1…9: add to it'],
      ['1…9', 'select a group · twice: centre on it'],
      ['wheel, arrows', 'zoom, pan · F: fit to units'],
      ['P', 'pause / resume'],
    ];
  }
  if (controls === 'avatar') {
    return [
      ['arrows / WASD', 'run (your player has the green marker)'],
      ['Space', 'shoot'],
      ['1…N', 'pass to the teammate with that number'],
      ['Q / Tab', 'control the next teammate'],
      ['E', 'auto: the player nearest the ball'],
      ['P', 'pause / resume'],
    ];
  }
  return [];
}

// -- RTS ---------------------------------------------------------------------------------------
export class RtsControls {
  constructor(host, seat) {
    this.host = host;
    this.seat = seat;
    this.model = host.model;
    this.selection = new Set();
    this.groups = new Map(); // digit -> Set of unit ids
    this.markers = []; // {kind: 'move'|'attack', x, y, target, at}
    this.drag = null; // {x0, y0, x1, y1, shift, moved}
    this.lastClick = { id: null, at: 0 };
    this.lastRecall = { group: null, at: 0 };
  }

  state() {
    const frame = this.host.frame();
    return frame ? frame.state : null;
  }

  isOwn(id) {
    const u = this.model.units[id];
    return Boolean(u) && u.team === this.seat;
  }

  isAlive(id, state = this.state()) {
    return Boolean(state) && state.hp[id] > 0;
  }

  ownLiving(state = this.state()) {
    if (!state) return [];
    return this.model.units.filter((u) => u.team === this.seat && state.hp[u.id] > 0).map((u) => u.id);
  }

  /** Drop the dead from the selection and the groups (each drawn frame). */
  prune(state) {
    for (const id of this.selection) if (!(state.hp[id] > 0)) this.selection.delete(id);
    for (const group of this.groups.values()) for (const id of group) if (!(state.hp[id] > 0)) group.delete(id);
  }

  /** What the renderer highlights. */
  scene() {
    const groupOf = new Map();
    for (const [digit, ids] of [...this.groups.entries()].sort((a, b) => b[0] - a[0])) {
      for (const id of ids) groupOf.set(id, digit);
    }
    const drag = this.drag && this.drag.moved ? this.drag : null;
    // The camera holds still from the press on, so the box stays over the units it was drawn on.
    return { seat: this.seat, selection: this.selection, markers: this.markers, dragBox: drag, groupOf, holdCamera: Boolean(this.drag) };
  }

  /** The living unit drawn under a canvas point (nearest centre within its radius + 6 px). */
  hitAt(x, y, filter) {
    let best = null;
    let bestD = Infinity;
    for (const hit of this.host.hits) {
      if (filter && !filter(hit.id)) continue;
      const d = Math.hypot(hit.x - x, hit.y - y);
      if (d <= hit.r + 6 && d < bestD) { best = hit.id; bestD = d; }
    }
    return best;
  }

  setSelection(ids, add = false) {
    if (!add) this.selection.clear();
    for (const id of ids) this.selection.add(id);
    this.host.inspect(this.selection.size === 1 ? [...this.selection][0] : null);
  }

  // -- mouse ---------------------------------------------------------------------------------
  mousedown(e, x, y) {
    if (e.button === 0) {
      const onMap = this.host.renderer.minimapToWorld(x, y);
      if (onMap) {
        this.host.setManualCamera();
        this.host.renderer.centreOn(onMap.x, onMap.y);
        return true;
      }
      this.drag = { x0: x, y0: y, x1: x, y1: y, shift: e.shiftKey, moved: false };
      return true;
    }
    if (e.button === 2) {
      const onMap = this.host.renderer.minimapToWorld(x, y);
      this.order(x, y, onMap);
      return true;
    }
    return false;
  }

  mousemove(x, y) {
    if (!this.drag) return;
    this.drag.x1 = x;
    this.drag.y1 = y;
    if (Math.hypot(x - this.drag.x0, y - this.drag.y0) > DRAG_PX) this.drag.moved = true;
  }

  mouseup(e, x, y) {
    const drag = this.drag;
    if (!drag || e.button !== 0) return;
    this.drag = null;
    drag.x1 = x;
    drag.y1 = y;
    if (drag.moved) this.boxSelect(drag);
    else this.clickSelect(x, y, drag.shift);
  }

  cancelDrag() {
    this.drag = null;
  }

  boxSelect(box) {
    const x0 = Math.min(box.x0, box.x1); const x1 = Math.max(box.x0, box.x1);
    const y0 = Math.min(box.y0, box.y1); const y1 = Math.max(box.y0, box.y1);
    const state = this.state();
    const ids = this.host.hits.filter((h) => this.isOwn(h.id) && this.isAlive(h.id, state)
      && h.x >= x0 - h.r * 0.5 && h.x <= x1 + h.r * 0.5 && h.y >= y0 - h.r * 0.5 && h.y <= y1 + h.r * 0.5).map((h) => h.id);
    this.setSelection(ids, box.shift);
  }

  clickSelect(x, y, shift) {
    const state = this.state();
    const id = this.hitAt(x, y, (u) => this.isAlive(u, state));
    const now = performance.now();
    if (id === null) {
      if (!shift) this.setSelection([]);
      this.lastClick = { id: null, at: now };
      return;
    }
    if (!this.isOwn(id)) {
      this.host.inspect(id); // look at an enemy without losing the selection
      return;
    }
    const double = this.lastClick.id === id && now - this.lastClick.at < DOUBLE_MS;
    this.lastClick = { id, at: now };
    if (double) {
      // All own living units of that kind on screen.
      const kind = this.model.units[id].kind;
      const { w, h } = this.host.renderer;
      const ids = this.host.hits.filter((g) => this.isOwn(g.id) && this.isAlive(g.id, state)
        && this.model.units[g.id].kind === kind && g.x >= 0 && g.y >= 0 && g.x <= w && g.y <= h).map((g) => g.id);
      this.setSelection(ids, shift);
      return;
    }
    if (shift) {
      if (this.selection.has(id)) this.selection.delete(id);
      else this.selection.add(id);
      this.host.inspect(this.selection.size === 1 ? [...this.selection][0] : null);
    } else {
      this.setSelection([id]);
    }
  }

  /** Right-click: attack the enemy under the cursor, else move to the cell there. */
  order(x, y, onMinimap) {
    const state = this.state();
    if (!state) return;
    const units = [...this.selection].filter((id) => this.isAlive(id, state));
    if (!units.length) {
      this.host.toast('select marines first: drag a box around them, or press A');
      return;
    }
    const now = performance.now();
    const enemy = onMinimap ? null : this.hitAt(x, y, (u) => !this.isOwn(u) && this.isAlive(u, state));
    if (enemy !== null) {
      if (this.sendOrder(units, 'attack', { target: enemy })) this.mark({ kind: 'attack', target: enemy, at: now });
      return;
    }
    const world = onMinimap || this.host.renderer.toWorld(x, y);
    if (!world) return;
    const cx = clamp(Math.floor(world.x), 0, this.model.width - 1);
    const cy = clamp(Math.floor(world.y), 0, this.model.height - 1);
    if (this.sendOrder(units, 'move', { x: cx, y: cy })) this.mark({ kind: 'move', x: cx, y: cy, at: now });
  }

  mark(marker) {
    this.markers.push(marker);
    if (this.markers.length > MARKERS_KEPT) this.markers.shift();
  }

  sendOrder(units, order, extra = {}) {
    let ok = true;
    for (let k = 0; k < units.length; k += MAX_UNITS_PER_ORDER) {
      ok = this.host.send({ type: 'order', units: units.slice(k, k + MAX_UNITS_PER_ORDER), order, ...extra }) && ok;
    }
    return ok;
  }

  selectedLiving() {
    const state = this.state();
    return [...this.selection].filter((id) => this.isAlive(id, state));
  }

  // -- keys ------------------------------------------------------------------------------------
  key(e) {
    const digit = digitOf(e);
    if (digit !== null) {
      if (e.ctrlKey || e.metaKey) {
        const ids = this.selectedLiving();
        if (ids.length) {
          this.groups.set(digit, new Set(ids));
          this.host.toast(`group ${digit}: ${ids.length} marine${ids.length > 1 ? 's' : ''}`, 'info');
        } else {
          this.groups.delete(digit);
        }
        return true;
      }
      if (e.altKey) return false;
      if (e.shiftKey) {
        const group = this.groups.get(digit) || new Set();
        for (const id of this.selectedLiving()) group.add(id);
        this.groups.set(digit, group);
        return true;
      }
      this.recall(digit);
      return true;
    }
    switch (plainLetter(e)) {
      case 'a':
        this.setSelection(this.ownLiving());
        return true;
      case 'h':
      case 's': {
        const units = this.selectedLiving();
        if (!units.length) {
          this.host.toast('select marines first: drag a box around them, or press A');
          return true;
        }
        this.sendOrder(units, plainLetter(e) === 'h' ? 'hold' : 'stop');
        return true;
      }
      default:
        break;
    }
    if (e.key === 'Escape') {
      this.setSelection([]);
      return true;
    }
    return false;
  }

  recall(digit) {
    const group = this.groups.get(digit);
    const state = this.state();
    const ids = group ? [...group].filter((id) => this.isAlive(id, state)) : [];
    if (!ids.length) {
      this.host.toast(`no group ${digit} (make one with Ctrl+${digit})`, 'info');
      return;
    }
    this.setSelection(ids);
    const now = performance.now();
    if (this.lastRecall.group === digit && now - this.lastRecall.at < DOUBLE_MS) {
      const cx = ids.reduce((a, id) => a + state.x[id], 0) / ids.length + 0.5;
      const cy = ids.reduce((a, id) => a + state.y[id], 0) / ids.length + 0.5;
      this.host.setManualCamera();
      this.host.renderer.centreOn(cx, cy);
      this.lastRecall = { group: null, at: 0 };
    } else {
      this.lastRecall = { group: digit, at: now };
    }
  }

  keyup() {
    return false;
  }

  blur() {
    this.drag = null;
  }

  resync() {}

  /** The groups for the side panel: "groups: 1 (5), 2 (3)". */
  groupsText() {
    const groups = [...this.groups.entries()].filter(([, ids]) => ids.size).sort((a, b) => a[0] - b[0]);
    return groups.length ? `groups: ${groups.map(([digit, ids]) => `${digit} (${ids.size})`).join(', ')}` : '';
  }
}

// -- soccer ------------------------------------------------------------------------------------
export class SoccerControls {
  constructor(host, seat) {
    this.host = host;
    this.seat = seat;
    this.model = host.model;
    const n = this.model.config.players || Math.floor(this.model.units.length / 2);
    this.team = this.model.units.filter((u) => u.team === seat).map((u) => u.id).sort((a, b) => a - b);
    this.n = n;
    this.held = []; // held direction keys, newest last: [{code, direction}]
    this.sentDirection = undefined; // what the server holds (undefined: unknown)
    this.switched = null; // the unit picked with Q, or null: auto
    this.retryTimer = null;
  }

  /** The player this seat controls now: the switched one, else the own player nearest the ball
   * holder (Manhattan distance; ties: lowest id), as ai/human.py decides. */
  controlled(state = this.host.frame()?.state) {
    if (!state) return null;
    if (this.switched !== null && this.team.includes(this.switched)) return this.switched;
    const holder = state.ball_holder;
    if (holder === undefined || holder === null) return this.team[0] ?? null;
    const hx = state.x[holder];
    const hy = state.y[holder];
    let best = null;
    let bestD = Infinity;
    for (const id of this.team) {
      const d = Math.abs(state.x[id] - hx) + Math.abs(state.y[id] - hy);
      if (d < bestD || (d === bestD && id < best)) { best = id; bestD = d; }
    }
    return best;
  }

  prune() {}

  scene() {
    return { seat: this.seat, controlled: this.controlled() };
  }

  mousedown() { return false; }

  mousemove() {}

  mouseup() {}

  cancelDrag() {}

  key(e) {
    const direction = e.ctrlKey || e.metaKey || e.altKey ? undefined : DIRECTION_KEYS[e.code];
    if (direction) {
      if (!e.repeat) {
        this.held = this.held.filter((k) => k.code !== e.code);
        this.held.push({ code: e.code, direction });
        this.syncInput();
      }
      return true;
    }
    if (e.ctrlKey || e.metaKey || e.altKey) return false;
    if (e.key === ' ' || e.code === 'Space') {
      if (!e.repeat) this.shoot();
      return true;
    }
    if (e.key === 'Tab') {
      if (!e.repeat) this.switchNext();
      return true;
    }
    const digit = digitOf(e);
    if (digit !== null) {
      if (!e.repeat) this.pass(digit);
      return true;
    }
    switch (plainLetter(e)) {
      case 'q':
        if (!e.repeat) this.switchNext();
        return true;
      case 'e':
        if (!e.repeat) this.switchTo(null);
        return true;
      default:
        return false;
    }
  }

  keyup(e) {
    const before = this.held.length;
    this.held = this.held.filter((k) => k.code !== e.code);
    if (this.held.length !== before) {
      this.syncInput();
      return true;
    }
    return false;
  }

  /** The window lost the keyboard: every key counts as released. */
  blur() {
    this.held = [];
    this.syncInput();
  }

  /** After a reconnect the server may hold another direction: send ours again. */
  resync() {
    this.sentDirection = undefined;
    this.syncInput();
    if (this.switched !== null) this.host.send({ type: 'switch', unit: this.switched });
  }

  /** Send the held direction when it differs from the one sent; retry while sending fails. */
  syncInput() {
    clearTimeout(this.retryTimer);
    const want = this.held.length ? this.held[this.held.length - 1].direction : null;
    if (want === this.sentDirection) return;
    if (this.host.send({ type: 'input', direction: want })) this.sentDirection = want;
    else this.retryTimer = setTimeout(() => this.syncInput(), 300);
  }

  shoot() {
    const state = this.host.frame()?.state;
    if (state && this.controlled(state) !== state.ball_holder) this.host.toast('you do not have the ball', 'info');
    this.host.send({ type: 'kick', action: 'shoot' });
  }

  pass(digit) {
    if (digit > this.team.length) return;
    const to = this.team[digit - 1];
    const state = this.host.frame()?.state;
    const me = this.controlled(state);
    if (to === me) {
      this.host.toast(`${digit} is you: pass with another teammate's number`, 'info');
      return;
    }
    if (state && me !== state.ball_holder) this.host.toast('you do not have the ball', 'info');
    this.host.send({ type: 'kick', action: 'pass', to });
  }

  switchNext() {
    const me = this.controlled();
    const k = this.team.indexOf(me);
    this.switchTo(this.team[(k + 1) % this.team.length]);
  }

  switchTo(unit) {
    if (this.host.send({ type: 'switch', unit })) {
      this.switched = unit;
      this.host.toast(unit === null ? 'auto: you play whoever is nearest the ball'
        : `you control ${TEAM_NAMES[this.seat]} ${unit} (key ${this.team.indexOf(unit) + 1})`, 'info');
    }
  }

  groupsText() {
    return this.switched === null ? 'control: auto (nearest the ball)' : `control: player ${this.team.indexOf(this.switched) + 1} (E: auto)`;
  }
}
