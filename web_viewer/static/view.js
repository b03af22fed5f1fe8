// The match view: one page for live matches (/watch/<id>), replays (/replay/<file>) and playing a
// seat (/play/<id>?token=...: the live view over /ws/play, plus the controls of play.js).
//
// Both modes feed the same drawing code from frames; a live match shows the newest frame, a
// replay a playback cursor over frames loaded in chunks.  Unit positions are blended between
// the previous and the current frame on every animation frame.
//
// Test hook: window.arenaView = {tick, mode ('live' | 'replay' | 'play'), game, unitsDrawn,
// selected, lastEventJump, ready, glyphs, playing, error, camera ({s, ox, oy}: canvas px = o +
// cell * s), lastState (the newest frame's state), events (the last live events, with their
// tick), paused, seat (null for a spectator), selection (RTS: the selected unit ids), controlled
// (soccer: the player the seat controls), sentCommands, lastCommand, shareLink (once copied),
// panels (the win-probability panels' state: panels.js `hookData`)},
// refreshed on every drawn frame, and the canvas's data-tick attribute.

import { buildModel, clamp, el, fetchJSON, TEAM_COLORS, TEAM_NAMES } from './common.js';
import { describeEvents, frameEvents } from './events.js';
import { Hud } from './hud.js';
import { LiveSource } from './live_source.js';
import { markSide, Panels } from './panels.js';
import { ReplaySource } from './replay_source.js';
import { RtsRenderer } from './draw_rts.js';
import { SoccerRenderer } from './draw_soccer.js';
import { SceneRenderer } from './draw_scene.js';
import { controlsHelp, RtsControls, SoccerControls } from './play.js';

const $ = (id) => document.getElementById(id);
/** The drawings, by the game kit's `view`, and the controls, by its `controls` (arena/games/kit.py);
 * a kit with a scene description but a view this viewer lacks gets the generic drawing. */
const RENDERERS = { squads: RtsRenderer, pitch: SoccerRenderer, scene: SceneRenderer };
const CONTROLS = { orders: RtsControls, avatar: SoccerControls };
const RECENT_TICKS = 30;
const FEED_LINES = 80;
const EVENTS_KEPT = 400;
const TOAST_MS = 3500;
const PAN_PX = 60;
const SPEEDS = [0.25, 0.5, 1, 2, 4, 8, 16];
const ICON_PLAY = '<svg viewBox="0 0 16 16" width="16" height="16"><path d="M4 2l10 6-10 6z" fill="currentColor"/></svg>';
const ICON_PAUSE = '<svg viewBox="0 0 16 16" width="16" height="16"><path d="M3 2h4v12H3zM9 2h4v12H9z" fill="currentColor"/></svg>';

const hook = {
  tick: null, mode: null, game: null, unitsDrawn: 0, selected: null, lastEventJump: null, ready: false, error: null,
  camera: null, lastState: null, events: [], paused: false, seat: null, selection: [], controlled: null,
  sentCommands: 0, lastCommand: null,
};
window.arenaView = hook;

class View {
  constructor() {
    this.canvas = $('canvas');
    this.ctx = this.canvas.getContext('2d');
    this.model = null;
    this.renderer = null;
    this.hud = null;
    this.source = null;
    this.selected = null;
    this.hits = [];
    this.options = { fit: true, ranges: false };
    this.shown = null; // {prev, cur}: the frames on screen
    this.lastNow = null;
    this.lastTickDrawn = null;
    this.snapCamera = true;
    // live
    this.arrivedAt = 0;
    this.periodMs = 100;
    this.feed = [];
    this.feedVersion = 0;
    // replay
    this.pos = 0;
    this.playing = false;
    this.speed = 1;
    this.lastJumpAt = 0;
    // playing
    this.seat = null;
    this.controls = null;
    this.paused = false;
    this.events = [];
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

  setup(header, mode, kit) {
    this.model = buildModel(header, kit);
    hook.game = this.model.game;
    hook.mode = this.playMode ? 'play' : mode;
    const Renderer = RENDERERS[this.model.view] || (this.model.kit.scene ? SceneRenderer : null);
    if (!Renderer) throw new Error(`this viewer cannot draw the game ${JSON.stringify(header.game)}`);
    this.renderer = new Renderer(this.model);
    this.hud = new Hud(this.model, mode);
    this.panels = new Panels(this.model, { onSeek: mode === 'replay' ? (tick) => this.seek(tick) : null, player: Boolean(this.playMode) });
    const squads = this.model.view === 'squads'; // a camera over units on a map, with its options
    $('opt-fit-wrap').hidden = !squads;
    $('opt-ranges-wrap').hidden = !squads;
    $('options').hidden = !squads;
    this.snapCamera = true;
    this.shown = null;
    this.lastTickDrawn = null;
    if (this.seat !== null) this.startPlaying();
  }

  // -- playing ---------------------------------------------------------------------------------
  /** The seat is known and the header read: make the controls and the play panel. */
  startPlaying() {
    if (!this.model || this.seat === null || (this.controls && this.controls.seat === this.seat)) return;
    const self = this;
    const host = {
      model: this.model,
      send: (command) => this.send(command),
      toast: (text, kind) => this.toast(text, kind),
      frame: () => (this.shown ? this.shown.cur : null),
      inspect: (id) => { this.selected = id; },
      setManualCamera: () => this.setManualCamera(),
      get hits() { return self.hits; },
      get renderer() { return self.renderer; },
    };
    const Controls = CONTROLS[this.model.controls];
    this.controls = Controls ? new Controls(host, this.seat) : null;
    if (!this.controls) {
      this.fail(`there are no browser controls for ${this.model.game}`);
      return;
    }
    hook.seat = this.seat;
    const side = $('play-side');
    side.textContent = TEAM_NAMES[this.seat];
    side.style.color = TEAM_COLORS[this.seat];
    $('play-help').replaceChildren(...controlsHelp(this.model.controls).map(([keys, what]) => [
      el('dt', {}, keys.split(/(\s*\/\s*|,\s*)/).map((k) => (/^[\s/,]+$/.test(k) || !k ? k : el('kbd', {}, k)))),
      el('dd', {}, what)]).flat());
    $('play-panel').hidden = false;
    const help = $('play-help-box');
    try { help.open = localStorage.getItem('arena.helpClosed') !== '1'; } catch (_) { /* private mode */ }
    help.addEventListener('toggle', () => {
      try { localStorage.setItem('arena.helpClosed', help.open ? '0' : '1'); } catch (_) { /* private mode */ }
    });
    // Keys belong to the game: a clicked button or summary must not keep the focus (Space, Tab).
    $('play-panel').addEventListener('click', (e) => {
      const target = e.target.closest('button, summary');
      if (target) setTimeout(() => target.blur(), 0);
    });
    $('mode-badge').textContent = 'PLAYING';
    $('mode-badge').className = 'badge live play';
    this.canvas.classList.add(`play-${this.model.game}`);
  }

  /** Send a command of the seat; counts it, and says so when it cannot go out. */
  send(command) {
    if (!this.source || typeof this.source.send !== 'function') return false;
    if (!this.source.send(command)) {
      this.toast(this.source.open ? 'too many commands: slow down a little' : 'not connected: the command was not sent');
      return false;
    }
    hook.sentCommands = this.source.sent;
    hook.lastCommand = command;
    return true;
  }

  togglePause() {
    if (this.seat === null) {
      this.toast('only the player can pause', 'info');
      return;
    }
    this.send({ type: 'pause', paused: !this.paused });
  }

  setPaused(paused) {
    this.paused = paused;
    hook.paused = paused;
    const node = $('paused');
    node.hidden = !paused;
    node.textContent = this.seat !== null ? 'PAUSED · P to resume' : 'PAUSED by the player';
    const button = $('btn-pause');
    if (button) button.textContent = paused ? 'resume' : 'pause';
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

  /** Late joiners learn the paused state from the match list (the stream only tells changes). */
  async readPaused(matchId) {
    try {
      const list = await fetchJSON('/api/matches');
      const match = (list.matches || []).find((m) => m.id === matchId);
      if (match && typeof match.paused === 'boolean' && match.paused !== this.paused) this.setPaused(match.paused);
    } catch (_) { /* the stream will tell */ }
  }

  shareLink() {
    const url = `${location.origin}/watch/${encodeURIComponent(this.matchId)}`;
    const done = () => this.toast(`spectator link copied: ${url}`, 'info');
    const fallback = () => {
      const area = el('textarea', { readonly: true });
      area.value = url;
      document.body.append(area);
      area.select();
      let ok = false;
      try { ok = document.execCommand('copy'); } catch (_) { ok = false; }
      area.remove();
      if (ok) done();
      else this.toast(`copy this spectator link: ${url}`, 'info');
    };
    hook.shareLink = url;
    if (navigator.clipboard && window.isSecureContext) navigator.clipboard.writeText(url).then(done, fallback);
    else fallback();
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
    if (!this.model || this.model.view !== 'squads' || !this.renderer || this.mode === 'replay' && !this.renderer.camera) return;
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

  // -- live ------------------------------------------------------------------------------------
  startLive(matchId, token = null) {
    hook.mode = token === null ? 'live' : 'play';
    this.playMode = token !== null;
    this.mode = 'live';
    this.matchId = matchId;
    $('mode-badge').textContent = 'LIVE';
    $('mode-badge').className = 'badge live';
    if (token !== null) {
      $('btn-share').addEventListener('click', () => this.shareLink());
      $('btn-pause').addEventListener('click', () => this.togglePause());
    }
    this.readPaused(matchId);
    this.source = new LiveSource(matchId, {
      onSeat: (message) => {
        this.seat = message.seat === 0 || message.seat === 1 ? message.seat : null;
        this.startPlaying();
      },
      onPaused: (paused) => this.setPaused(paused),
      onHeader: (header, kit) => {
        if (this.model && this.model.header.start_time === header.start_time && this.model.header.seed === header.seed) return;
        try {
          this.setup(header, 'live', kit);
        } catch (err) {
          this.fail(String(err.message || err));
          return;
        }
        this.feed = [];
        this.feedVersion += 1;
        this.hud.setMessage('waiting for the first frame…');
        this.hud.setConnection(this.connection || '');
        if (this.controls) {
          $('mode-badge').textContent = 'PLAYING';
          $('mode-badge').className = 'badge live play';
        }
      },
      onFrame: (frame) => this.liveFrame(frame),
      onStats: (msg) => this.hud && this.hud.setStats(msg.teams, 'Decision time (live)'),
      onResult: (result) => this.liveResult(result),
      onError: (message, fatal, what) => {
        if (fatal && what === 'seat') this.fail(`Cannot play this seat: ${message}. Start a new game from the lobby.`);
        else if (fatal) this.fail(`Match not found: ${message}`);
        else {
          console.warn('server:', message);
          this.toast(`server: ${message}`);
        }
      },
      onStatus: (status) => {
        if (this.result && status === 'ended') return; // keep "match over" and the replay link
        if (status === 'live' && this.connection && this.connection !== 'live' && this.connection !== 'connecting') {
          this.readPaused(matchId);
        }
        if (status === 'live' && this.controls) this.controls.resync();
        this.connection = status;
        if (this.hud) this.hud.setConnection(status);
        else $('connection').textContent = status;
      },
    }, token);
    this.source.connect();
  }

  liveFrame(frame) {
    if (!this.model) return;
    const now = performance.now();
    const cur = this.shown && this.shown.cur;
    if (cur && frame.tick <= cur.tick) {
      // The newest frame again (a reconnect): nothing new to blend or to list.
      if (frame.tick === cur.tick) this.shown.cur = frame;
      return;
    }
    if (cur) {
      const interval = now - this.arrivedAt;
      const nominal = 1000 / this.model.tps;
      // Blend over the measured frame interval (bounded), so bursts and stalls stay smooth.
      this.periodMs = clamp(0.7 * this.periodMs + 0.3 * interval, nominal * 0.5, nominal * 2);
    } else {
      this.periodMs = 1000 / this.model.tps;
    }
    this.shown = { prev: cur || null, cur: frame };
    this.arrivedAt = now;
    const events = frameEvents(frame);
    for (const e of events) this.events.push(e.tick === undefined ? { tick: frame.tick, ...e } : e);
    if (this.events.length > EVENTS_KEPT) this.events.splice(0, this.events.length - EVENTS_KEPT);
    this.panels.liveFrame(frame, events);
    const lines = describeEvents(this.model, frame.tick, events);
    if (lines.length) {
      this.feed = lines.reverse().concat(this.feed).slice(0, FEED_LINES);
      this.feedVersion += 1;
    }
    this.hud.setMessage(null);
  }

  liveResult(result) {
    if (!this.hud) return;
    this.result = result;
    // /watch/demo follows the server's demo: the next demo match starts a few seconds later.
    if (this.matchId === 'demo') setTimeout(() => window.location.reload(), 6000);
    this.hud.setBanner({ winner: result.winner, score: result.score, reason: result.end_reason });
    this.panels.setResult(result);
    if (result.stats && result.timing) {
      const teams = (result.timing.teams || []).map((t, i) => ({ ...t, faults: result.stats.teams?.[i]?.faults }));
      this.hud.setStats(teams, 'Decision time (match)');
    }
    const replay = typeof result.replay === 'string' ? result.replay.split(/[\\/]/).pop() : null;
    if (replay) {
      const link = $('connection');
      link.replaceChildren();
      const a = document.createElement('a');
      a.href = `/replay/${encodeURIComponent(replay)}`;
      a.textContent = 'match over · watch the replay';
      link.append(a);
      return;
    }
    this.hud.setConnection('match over');
  }

  // -- replay ----------------------------------------------------------------------------------
  async startReplay(file) {
    hook.mode = 'replay';
    this.mode = 'replay';
    $('mode-badge').textContent = 'REPLAY';
    $('mode-badge').className = 'badge replay';
    const source = new ReplaySource(file);
    this.source = source;
    try {
      await source.open();
      this.setup(source.header, 'replay', source.kit);
    } catch (err) {
      this.fail(`Cannot open the replay ${file}: ${err.message || err}`);
      return;
    }
    const params = new URLSearchParams(location.search);
    const asked = params.has('tick') ? Number.parseInt(params.get('tick'), 10) : NaN;
    this.pos = Number.isFinite(asked) ? clamp(asked, source.firstTick, source.lastTick) : source.firstTick;
    this.playing = !Number.isFinite(asked);
    if (params.has('speed')) {
      const speed = Number(params.get('speed'));
      if (SPEEDS.includes(speed)) this.speed = speed;
    }
    $('speed').value = String(this.speed);
    this.setupControls();
    this.hud.setMessage('loading frames…');
    if (source.result) {
      const r = source.result;
      const teams = (r.timing?.teams || []).map((t, i) => ({ ...t, faults: r.stats?.teams?.[i]?.faults }));
      this.hud.setStats(teams.length ? teams : null, 'Decision time (match)');
    }
    source.ensure(Math.floor(this.pos), 200).catch(() => {});
    const [, summary] = await Promise.all([source.loadEvents(), this.loadSummary()]);
    this.panels.setReplay(summary, source.firstTick, source.lastTick, source.events);
    this.drawScrubMarks();
    this.feedVersion += 1;
  }

  /** The replay's summary and timeline (null when the server cannot fold them: the panels stay hidden). */
  async loadSummary() {
    try {
      return await fetchJSON(`${this.source.base}/summary`);
    } catch (err) {
      console.warn('replay summary:', err);
      return null;
    }
  }

  setupControls() {
    const source = this.source;
    $('controls').hidden = false;
    const scrub = $('scrub');
    scrub.min = String(source.firstTick);
    scrub.max = String(source.lastTick);
    scrub.value = String(Math.floor(this.pos));
    scrub.addEventListener('input', () => this.seek(Number(scrub.value)));
    $('btn-play').addEventListener('click', () => this.togglePlay());
    $('btn-back').addEventListener('click', () => this.step(-1));
    $('btn-fwd').addEventListener('click', () => this.step(1));
    $('btn-prev-event').addEventListener('click', () => this.jump(-1));
    $('btn-next-event').addEventListener('click', () => this.jump(1));
    $('speed').addEventListener('change', (e) => { this.speed = Number(e.target.value) || 1; e.target.blur(); });
    this.updateControls();
  }

  drawScrubMarks() {
    const source = this.source;
    const marks = $('scrub-marks');
    marks.replaceChildren();
    const span = Math.max(1, source.lastTick - source.firstTick);
    const seen = new Set();
    for (const e of source.events) {
      if (!source.jumpKinds.has(e.type)) continue;
      const key = `${e.tick}|${e.type}`;
      if (seen.has(key) || seen.size > 600) continue;
      seen.add(key);
      const mark = document.createElement('span');
      mark.className = `mark mark-${e.type}`;
      mark.style.left = `${(100 * (e.tick - source.firstTick)) / span}%`;
      const side = markSide(e);
      if (side !== null) mark.style.background = TEAM_COLORS[side];
      mark.title = `tick ${e.tick}: ${e.type}`;
      marks.append(mark);
    }
  }

  updateControls() {
    if (this.mode !== 'replay') return;
    const tick = Math.floor(this.pos);
    const button = $('btn-play');
    if (button.dataset.playing !== String(this.playing)) {
      button.dataset.playing = String(this.playing);
      button.innerHTML = this.playing ? ICON_PAUSE : ICON_PLAY;
      button.setAttribute('aria-label', this.playing ? 'pause' : 'play');
      button.classList.toggle('playing', this.playing);
    }
    const scrub = $('scrub');
    if (document.activeElement !== scrub || !this.scrubbing) scrub.value = String(tick);
    $('scrub-label').textContent = `${tick} / ${this.source.lastTick}`;
  }

  writeUrl() {
    if (this.mode !== 'replay') return;
    const params = new URLSearchParams(location.search);
    params.set('tick', String(Math.floor(this.pos)));
    const url = `${location.pathname}?${params.toString()}${location.hash}`;
    if (url !== `${location.pathname}${location.search}${location.hash}`) history.replaceState(null, '', url);
  }

  togglePlay(force) {
    if (this.mode !== 'replay') return;
    const play = force === undefined ? !this.playing : force;
    if (play && Math.floor(this.pos) >= this.source.lastTick) this.pos = this.source.firstTick;
    this.playing = play;
    if (!play) {
      this.pos = Math.floor(this.pos);
      this.writeUrl();
    }
    this.updateControls();
  }

  seek(tick) {
    if (this.mode !== 'replay') return;
    const source = this.source;
    this.pos = clamp(Math.round(tick), source.firstTick, source.lastTick);
    source.ensure(this.pos, 200).catch(() => {});
    this.writeUrl();
    this.updateControls();
  }

  step(delta) {
    if (this.mode !== 'replay') return;
    this.playing = false;
    this.seek(Math.floor(this.pos) + delta);
  }

  jump(direction) {
    if (this.mode !== 'replay') return;
    const ticks = this.source.jumpTicks();
    let from = Math.floor(this.pos);
    // Pressing "previous" again soon after a jump while playing goes on to the one before.
    const last = hook.lastEventJump;
    if (direction < 0 && this.playing && last && performance.now() - this.lastJumpAt < 1500) from = Math.min(from, last.tick);
    let target = null;
    if (direction > 0) target = ticks.find((t) => t > from);
    else for (let i = ticks.length - 1; i >= 0; i -= 1) if (ticks[i] < from) { target = ticks[i]; break; }
    if (target === null || target === undefined) {
      this.flash(direction > 0 ? 'no later kill or goal' : 'no earlier kill or goal');
      return;
    }
    const types = this.source.eventsAt(target).filter((e) => this.source.jumpKinds.has(e.type)).map((e) => e.type);
    const kinds = [...new Set(types.length ? types : (this.source.eventsByTick.get(target) || []).map((e) => e.type))];
    hook.lastEventJump = { from: Math.floor(this.pos), tick: target, direction, types: kinds };
    this.lastJumpAt = performance.now();
    this.seek(target);
  }

  flash(text) {
    const node = $('scrub-label');
    node.dataset.note = text;
    node.classList.add('note');
    clearTimeout(this.flashTimer);
    this.flashTimer = setTimeout(() => node.classList.remove('note'), 1200);
  }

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
        if (!e.repeat) this.togglePause();
        return;
      }
    }
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    const replay = this.mode === 'replay';
    const rtsLive = !replay && this.model && this.model.view === 'squads' && this.renderer && this.renderer.camera;
    let handled = true;
    switch (e.key) {
      case ' ':
      case 'k':
        if (replay) this.togglePlay(); else handled = false;
        break;
      case 'ArrowLeft':
        if (replay) this.step(e.shiftKey ? -10 : -1); else if (rtsLive) this.pan(-PAN_PX, 0); else handled = false;
        break;
      case 'ArrowRight':
        if (replay) this.step(e.shiftKey ? 10 : 1); else if (rtsLive) this.pan(PAN_PX, 0); else handled = false;
        break;
      case 'ArrowUp':
        if (rtsLive) this.pan(0, -PAN_PX); else handled = false;
        break;
      case 'ArrowDown':
        if (rtsLive) this.pan(0, PAN_PX); else handled = false;
        break;
      case 'PageUp':
      case '[':
        if (replay) this.jump(-1); else handled = false;
        break;
      case 'PageDown':
      case ']':
        if (replay) this.jump(1); else handled = false;
        break;
      case 'Home':
        if (replay) this.seek(this.source.firstTick); else handled = false;
        break;
      case 'End':
        if (replay) this.seek(this.source.lastTick); else handled = false;
        break;
      case '+':
      case '=':
      case '-': {
        if (!replay) { handled = false; break; }
        const i = SPEEDS.indexOf(this.speed);
        this.speed = SPEEDS[clamp(i + (e.key === '-' ? -1 : 1), 0, SPEEDS.length - 1)];
        $('speed').value = String(this.speed);
        break;
      }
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
  /** The frames to draw now and the blend between them. */
  pick(now) {
    if (this.mode === 'live') {
      if (!this.shown) return null;
      const alpha = this.shown.prev ? clamp((now - this.arrivedAt) / this.periodMs, 0, 1) : 1;
      return { prev: this.shown.prev, cur: this.shown.cur, alpha };
    }
    const source = this.source;
    if (!source || !this.model) return null;
    const dt = this.lastNow === null ? 0 : Math.min(now - this.lastNow, 250);
    if (this.playing) {
      const next = Math.min(this.pos + (dt / 1000) * this.model.tps * this.speed, source.lastTick);
      const t = Math.floor(next);
      if (source.has(t)) {
        this.pos = next;
        this.buffering = false;
      } else {
        this.buffering = true;
        source.ensure(t, 200).catch(() => {});
      }
      if (this.pos >= source.lastTick) {
        this.playing = false;
        this.pos = source.lastTick;
        this.writeUrl();
      }
    }
    const tick = Math.floor(this.pos);
    const cur = source.get(tick);
    if (!cur) {
      source.ensure(tick, 200).catch(() => {});
      return this.shown ? { ...this.shown, alpha: 1, stale: true } : null;
    }
    if (tick !== this.prefetchedAt) {
      this.prefetchedAt = tick;
      const ahead = Math.ceil(this.model.tps * this.speed * 15);
      source.ensure(tick, ahead).catch(() => {});
    }
    const prev = source.get(tick - 1);
    const alpha = this.playing && prev ? this.pos - tick : 1;
    this.shown = { prev, cur };
    return { prev, cur, alpha };
  }

  recent(tick) {
    const out = [];
    for (let t = tick - RECENT_TICKS + 1; t <= tick; t += 1) {
      let events;
      if (this.mode === 'replay') events = this.source.eventsAt(t);
      else {
        const f = this.source.get(t);
        events = f ? frameEvents(f) : null;
      }
      if (events && events.length) out.push({ tick: t, events });
    }
    return out;
  }

  replayFeed(tick) {
    const source = this.source;
    const lines = [];
    // Walk back tick by tick through loaded frames; beyond them, through the event index.
    let t = tick;
    const floor = Math.max(source.firstTick, tick - 2000);
    while (t >= floor && lines.length < FEED_LINES) {
      const events = source.eventsAt(t);
      if (events.length) lines.push(...describeEvents(this.model, t, events).reverse());
      t -= 1;
    }
    return lines.slice(0, FEED_LINES);
  }

  frame(now) {
    requestAnimationFrame((n) => this.frame(n));
    const pick = this.pick(now);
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
    if (this.controls) {
      this.controls.prune(pick.cur.state);
      scene.play = this.controls.scene();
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
      if (this.mode === 'replay') this.panels.atEnd(tick >= this.source.lastTick);
      const outcome = pick.cur.state && pick.cur.state.outcome;
      if (outcome) hud.setBanner(outcome);
      else if (this.mode === 'replay' || !this.result) hud.setBanner(null);
      this.canvas.dataset.tick = String(tick);
      if (this.mode === 'replay') {
        hud.setMessage(null);
        if (Array.isArray(pick.cur.decision_ms)) {
          const r = this.source.result;
          const teams = (r?.timing?.teams || [{}, {}]).map((t, i) => ({ ...t, faults: r?.stats?.teams?.[i]?.faults }));
          hud.setStats(teams, 'Decision time', pick.cur.decision_ms);
        }
      }
    }
    if (this.mode === 'replay') {
      hud.setFeed(this.replayFeed(tick), `${tick}|${this.feedVersion}|${this.source.frames.size}`);
      this.updateControls();
      $('stage').classList.toggle('buffering', Boolean(this.buffering || pick.stale));
    } else {
      hud.setFeed(this.feed, this.feedVersion);
    }
    const squad = this.controls && this.controls.selection ? [...this.controls.selection].sort((a, b) => a - b) : [];
    if (this.selected === null && squad.length > 1) hud.updateSquad(squad, pick.cur);
    else hud.updateSelection(this.selected, pick.cur);
    if (this.controls) {
      const status = this.controls.groupsText();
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
    hook.playing = this.mode === 'replay' ? this.playing : null;
    hook.lastState = this.mode === 'live' && this.source.newest ? this.source.newest.state : pick.cur.state;
    hook.events = this.events;
    hook.ready = true;
  }
}

const view = new View();
const path = location.pathname;
const live = path.match(/^\/watch\/([^/]+)\/?$/);
const replay = path.match(/^\/replay\/([^/]+)\/?$/);
const play = path.match(/^\/play\/([^/]+)\/?$/);
const token = new URLSearchParams(location.search).get('token');
if (live) view.startLive(decodeURIComponent(live[1]));
else if (replay) view.startReplay(decodeURIComponent(replay[1]));
else if (play && token) view.startLive(decodeURIComponent(play[1]), token);
else if (play) view.fail('This play link has no seat token: start a game from the lobby, or watch the match instead.');
else view.fail(`Nothing to show at ${path}: open /watch/<match id> or /replay/<file>.`);
