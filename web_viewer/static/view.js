// The match view: one page for live matches (/watch/<id>), replays (/replay/<file>) and playing a
// seat (/play/<id>?token=...: the live view over /ws/play, plus the controls of play.js).
//
// The View is the page's shell: the canvas and its renderer, the HUD, the panels, the mouse and
// the keys every mode shares, and the animation frame.  What differs between watching, playing
// and replaying is a mode object (live_mode.js: LiveMode, PlayMode; replay_mode.js: ReplayMode)
// behind one interface:
//   name ('live' | 'replay' | 'play', the test hook's mode), kind ('live' | 'replay', the HUD's
//   badge), canSeek, player (a seat's own view), keepsBanner, playing (null without a cursor),
//   controls (a player's, or null), events (the last live events);
//   start(), onSetup() (after the view built everything for a header), pick(now) -> {prev, cur,
//   alpha, stale?} | null, eventsAt(tick), feed(tick) -> [lines, key], tickDrawn(tick, frame),
//   drawn(pick), key(e) -> handled, seek(tick), lastState(pick); the live modes also togglePause().
// Unit positions are blended between the previous and the current frame on every animation frame.
//
// Test hook: window.arenaView = {tick, mode ('live' | 'replay' | 'play'), game, unitsDrawn,
// selected, lastEventJump, ready, glyphs, playing, error, camera ({s, ox, oy}: canvas px = o +
// cell * s), lastState (the newest frame's state), events (the last live events, with their
// tick), paused, seat (null for a spectator), selection (RTS: the selected unit ids), controlled
// (soccer: the player the seat controls), sentCommands, lastCommand, shareLink (once copied),
// panels (the win-probability panels' state: panels.js `hookData`)},
// refreshed on every drawn frame, and the canvas's data-tick attribute.

import { buildModel, clamp, el } from './common.js';
import { Hud } from './hud.js';
import { LiveMode, PlayMode } from './live_mode.js';
import { Panels } from './panels.js';
import { ReplayMode } from './replay_mode.js';
import { RtsRenderer } from './draw_rts.js';
import { SoccerRenderer } from './draw_soccer.js';
import { SceneRenderer } from './draw_scene.js';

const $ = (id) => document.getElementById(id);
/** The drawings, by the game kit's `view` (arena/games/kit.py); a kit with a scene description
 * but a view this viewer lacks gets the generic drawing. */
const RENDERERS = { squads: RtsRenderer, pitch: SoccerRenderer, scene: SceneRenderer };
const RECENT_TICKS = 30;
const TOAST_MS = 3500;

const hook = {
  tick: null, mode: null, game: null, unitsDrawn: 0, selected: null, lastEventJump: null, ready: false, error: null,
  camera: null, lastState: null, events: [], paused: false, seat: null, selection: [], controlled: null,
  sentCommands: 0, lastCommand: null,
};
window.arenaView = hook;

class View {
  constructor() {
    this.hook = hook;
    this.canvas = $('canvas');
    this.ctx = this.canvas.getContext('2d');
    this.mode = null;
    this.model = null;
    this.renderer = null;
    this.hud = null;
    this.panels = null;
    this.selected = null;
    this.hits = [];
    this.options = { fit: true, ranges: false };
    this.lastNow = null;
    this.lastTickDrawn = null;
    this.snapCamera = true;
    this.resize();
    new ResizeObserver(() => this.resize()).observe($('stage'));
    window.addEventListener('resize', () => this.resize());
    this.canvas.addEventListener('click', (e) => this.click(e));
    this.canvas.addEventListener('mousedown', (e) => this.mousedown(e));
    window.addEventListener('mousemove', (e) => this.mousemove(e));
    window.addEventListener('mouseup', (e) => this.mouseup(e));
    this.canvas.addEventListener('contextmenu', (e) => { if (this.controls) e.preventDefault(); });
    this.canvas.addEventListener('wheel', (e) => this.wheel(e), { passive: false });
    $('opt-fit').addEventListener('change', (e) => this.setFit(e.target.checked));
    $('opt-ranges').addEventListener('change', (e) => { this.options.ranges = e.target.checked; });
    window.addEventListener('keydown', (e) => this.key(e));
    window.addEventListener('keyup', (e) => this.keyup(e));
    window.addEventListener('blur', () => this.controls && this.controls.blur());
    requestAnimationFrame((now) => this.frame(now));
  }

  /** Show a mode (LiveMode, PlayMode or ReplayMode) and start it. */
  start(mode) {
    this.mode = mode;
    hook.mode = mode.name;
    mode.start();
  }

  /** A player's controls (play.js), or null. */
  get controls() {
    return this.mode ? this.mode.controls : null;
  }

  /** Canvas coordinates (CSS px from its top left) of a mouse event. */
  point(e) {
    const rect = this.canvas.getBoundingClientRect();
    return { x: e.clientX - rect.left, y: e.clientY - rect.top };
  }

  setFit(fit) {
    this.options.fit = fit;
    $('opt-fit').checked = fit;
    if (this.renderer && 'manual' in this.renderer) this.renderer.manual = false;
  }

  /** The RTS camera leaves "fit to units" for a manual one (zoom, pan, centring). */
  setManualCamera() {
    this.options.fit = false;
    $('opt-fit').checked = false;
  }

  resize() {
    const stage = $('stage');
    const w = Math.max(1, stage.clientWidth);
    const h = Math.max(1, stage.clientHeight);
    const dpr = window.devicePixelRatio || 1;
    this.w = w;
    this.h = h;
    this.dpr = dpr;
    this.canvas.style.width = `${w}px`;
    this.canvas.style.height = `${h}px`;
    const bw = Math.round(w * dpr);
    const bh = Math.round(h * dpr);
    if (this.canvas.width !== bw || this.canvas.height !== bh) {
      this.canvas.width = bw;
      this.canvas.height = bh;
    }
  }

  /** A header (and its game kit's client model) arrived: build the model, drawing, HUD and panels. */
  setup(header, kit) {
    const mode = this.mode;
    this.model = buildModel(header, kit);
    hook.game = this.model.game;
    hook.mode = mode.name;
    const Renderer = RENDERERS[this.model.view] || (this.model.kit.scene ? SceneRenderer : null);
    if (!Renderer) throw new Error(`this viewer cannot draw the game ${JSON.stringify(header.game)}`);
    this.renderer = new Renderer(this.model);
    this.hud = new Hud(this.model, mode.kind);
    this.panels = new Panels(this.model, { onSeek: mode.canSeek ? (tick) => mode.seek(tick) : null, player: mode.player });
    const squads = this.model.view === 'squads'; // a camera over units on a map, with its options
    $('opt-fit-wrap').hidden = !squads;
    $('opt-ranges-wrap').hidden = !squads;
    $('options').hidden = !squads;
    this.snapCamera = true;
    this.lastTickDrawn = null;
    mode.onSetup();
  }

  /** A short note over the stage (server errors, hints); never an alert. */
  toast(text, kind = 'error') {
    const box = $('toasts');
    const last = box.lastElementChild;
    if (last && last.textContent === text) {
      clearTimeout(last.timer);
      last.timer = setTimeout(() => last.remove(), TOAST_MS);
      return;
    }
    const node = el('div', { class: `toast ${kind}` }, text);
    box.append(node);
    while (box.children.length > 3) box.firstElementChild.remove();
    node.timer = setTimeout(() => node.remove(), TOAST_MS);
  }

  // -- mouse -----------------------------------------------------------------------------------
  mousedown(e) {
    if (!this.controls) return;
    if (document.activeElement && document.activeElement !== document.body) document.activeElement.blur();
    const { x, y } = this.point(e);
    if (this.controls.mousedown(e, x, y)) e.preventDefault();
  }

  mousemove(e) {
    if (!this.controls) return;
    const { x, y } = this.point(e);
    this.controls.mousemove(x, y);
  }

  mouseup(e) {
    if (!this.controls) return;
    const { x, y } = this.point(e);
    this.controls.mouseup(e, x, y);
  }

  wheel(e) {
    // Zooming needs the camera of a drawn frame.
    if (!this.model || this.model.view !== 'squads' || !this.renderer || !this.renderer.camera) return;
    e.preventDefault();
    const { x, y } = this.point(e);
    const delta = e.deltaMode === 1 ? e.deltaY * 33 : e.deltaY;
    this.setManualCamera();
    this.renderer.zoomAt(x, y, Math.exp(-clamp(delta, -300, 300) * 0.0015));
  }

  fail(text, fatal = true) {
    hook.error = text;
    const box = document.createElement('div');
    box.className = 'stage-error';
    const p = document.createElement('p');
    p.textContent = text;
    const a = document.createElement('a');
    a.href = '/';
    a.textContent = 'back to the lobby';
    box.append(p, a);
    if (this.hud) this.hud.setMessage(null, box);
    else {
      const node = $('message');
      node.hidden = false;
      node.replaceChildren(box);
    }
    if (fatal) console.error(text);
  }

  // -- keys ------------------------------------------------------------------------------------
  key(e) {
    const tag = e.target && e.target.tagName;
    if (tag === 'SELECT' || tag === 'TEXTAREA' || (tag === 'INPUT' && e.target.type !== 'range' && e.target.type !== 'checkbox')) return;
    if (this.controls) {
      if (this.controls.key(e)) {
        e.preventDefault();
        return;
      }
      if (!e.ctrlKey && !e.metaKey && !e.altKey && (e.key === 'p' || e.key === 'P')) {
        e.preventDefault();
        if (!e.repeat) this.mode.togglePause();
        return;
      }
    }
    if (e.ctrlKey || e.metaKey || e.altKey || !this.mode) return;
    let handled = this.mode.key(e);
    if (!handled) {
      handled = true;
      switch (e.key) {
        case 'f':
          if (this.model && this.model.view === 'squads') this.setFit(!this.options.fit);
          break;
        case 'r':
          if (this.model && this.model.view === 'squads') {
            this.options.ranges = !this.options.ranges;
            $('opt-ranges').checked = this.options.ranges;
          }
          break;
        case 'Escape':
          this.selected = null;
          break;
        default:
          handled = false;
      }
    }
    if (handled) e.preventDefault();
  }

  keyup(e) {
    if (this.controls && this.controls.keyup(e)) e.preventDefault();
  }

  pan(dx, dy) {
    this.setManualCamera();
    this.renderer.panBy(dx, dy);
  }

  click(e) {
    if (this.controls && this.model && this.model.controls === 'orders') return; // the controls select
    const rect = this.canvas.getBoundingClientRect();
    const x = e.clientX - rect.left;
    const y = e.clientY - rect.top;
    let best = null;
    let bestD = Infinity;
    for (const hit of this.hits) {
      const d = Math.hypot(hit.x - x, hit.y - y);
      if (d <= hit.r + 6 && d < bestD) { best = hit.id; bestD = d; }
    }
    this.selected = best;
  }

  // -- the animation frame ---------------------------------------------------------------------
  /** The events of the last RECENT_TICKS ticks (the renderers' fading effects). */
  recent(tick) {
    const out = [];
    for (let t = tick - RECENT_TICKS + 1; t <= tick; t += 1) {
      const events = this.mode.eventsAt(t);
      if (events && events.length) out.push({ tick: t, events });
    }
    return out;
  }

  frame(now) {
    requestAnimationFrame((n) => this.frame(n));
    const mode = this.mode;
    const pick = mode ? mode.pick(now) : null;
    const dt = this.lastNow === null ? 0 : (now - this.lastNow) / 1000;
    this.lastNow = now;
    if (!pick || !this.renderer) return;
    const ctx = this.ctx;
    ctx.setTransform(this.dpr, 0, 0, this.dpr, 0, 0);
    const tick = pick.cur.tick;
    const scene = {
      prev: pick.prev,
      cur: pick.cur,
      alpha: pick.alpha,
      tick,
      recent: this.recent(tick),
      options: this.options,
      selected: this.selected,
      snapCamera: this.snapCamera,
      play: null,
    };
    const controls = this.controls;
    if (controls) {
      controls.prune(pick.cur.state);
      scene.play = controls.scene();
    }
    let drawn;
    try {
      drawn = this.renderer.draw(ctx, this.w, this.h, scene, dt);
    } catch (err) {
      this.fail(`drawing failed: ${err.message || err}`);
      this.renderer = null;
      throw err;
    }
    this.snapCamera = false;
    this.hits = drawn.hits;
    if (drawn.transform) hook.camera = drawn.transform;
    else if (this.renderer.layout) {
      const { s, sx, sy } = this.renderer.layout(this.w, this.h);
      hook.camera = { s, ox: sx(0), oy: sy(0) };
    }

    const hud = this.hud;
    if (tick !== this.lastTickDrawn) {
      this.lastTickDrawn = tick;
      hud.setTick(tick);
      hud.updateScoreboard(pick.cur);
      this.panels.frame(pick.cur);
      const outcome = pick.cur.state && pick.cur.state.outcome;
      if (outcome) hud.setBanner(outcome);
      else if (!mode.keepsBanner) hud.setBanner(null);
      this.canvas.dataset.tick = String(tick);
      mode.tickDrawn(tick, pick.cur);
    }
    hud.setFeed(...mode.feed(tick));
    mode.drawn(pick);
    const squad = controls && controls.selection ? [...controls.selection].sort((a, b) => a - b) : [];
    if (this.selected === null && squad.length > 1) hud.updateSquad(squad, pick.cur);
    else hud.updateSelection(this.selected, pick.cur);
    if (controls) {
      const status = controls.groupsText();
      const node = $('play-status');
      if (node.textContent !== status) node.textContent = status;
      hook.selection = squad;
      hook.controlled = scene.play.controlled ?? null;
    }

    this.panels.draw();
    hook.panels = this.panels.hookData();
    hook.tick = tick;
    hook.unitsDrawn = drawn.unitsDrawn;
    hook.glyphs = drawn.hits; // [{id, x, y, r}] in CSS pixels from the canvas's top left
    hook.selected = this.selected;
    hook.playing = mode.playing;
    hook.lastState = mode.lastState(pick);
    hook.events = mode.events;
    hook.ready = true;
  }
}

const view = new View();
const path = location.pathname;
const live = path.match(/^\/watch\/([^/]+)\/?$/);
const replay = path.match(/^\/replay\/([^/]+)\/?$/);
const play = path.match(/^\/play\/([^/]+)\/?$/);
const token = new URLSearchParams(location.search).get('token');
if (live) view.start(new LiveMode(view, decodeURIComponent(live[1])));
else if (replay) view.start(new ReplayMode(view, decodeURIComponent(replay[1])));
else if (play && token) view.start(new PlayMode(view, decodeURIComponent(play[1]), token));
else if (play) view.fail('This play link has no seat token: start a game from the lobby, or watch the match instead.');
else view.fail(`Nothing to show at ${path}: open /watch/<match id> or /replay/<file>.`);
