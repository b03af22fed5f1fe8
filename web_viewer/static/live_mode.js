// The view's live modes: watching a match (/watch/<id>) and playing a seat of one
// (/play/<id>?token=...: the same stream over /ws/play, plus the controls of play.js, pausing and
// the spectator link).  Both show the newest frame of LiveSource, blended from the one before over
// the measured frame interval.  Modes of the view (the interface: view.js).

import { clamp, el, fetchJSON, TEAM_COLORS, TEAM_NAMES } from './common.js';
import { describeEvents, frameEvents } from './events.js';
import { LiveSource } from './live_source.js';
import { controlsHelp, RtsControls, SoccerControls } from './play.js';

const $ = (id) => document.getElementById(id);
/** The controls, by the game kit's `controls` (arena/games/kit.py). */
const CONTROLS = { orders: RtsControls, avatar: SoccerControls };
const FEED_LINES = 80;
const EVENTS_KEPT = 400;
const PAN_PX = 60;

export class LiveMode {
  constructor(view, matchId, token = null) {
    this.view = view;
    this.matchId = matchId;
    this.token = token;
    this.name = 'live';
    this.kind = 'live';
    this.canSeek = false;
    this.player = false;
    this.playing = null; // no playback cursor
    this.controls = null;
    this.source = null;
    this.shown = null; // {prev, cur}: the frames on screen
    this.arrivedAt = 0;
    this.periodMs = 100;
    this.feedLines = [];
    this.feedVersion = 0;
    this.events = []; // the last events, with their ticks (the test hook's `events`)
    this.result = null;
    this.connection = null;
    this.paused = false;
  }

  /** The result's banner stays once the match is over. */
  get keepsBanner() {
    return this.result !== null;
  }

  start() {
    $('mode-badge').textContent = 'LIVE';
    $('mode-badge').className = 'badge live';
    this.readPaused();
    this.source = new LiveSource(this.matchId, this.handlers(), this.token);
    this.source.connect();
  }

  /** What the stream's messages do. */
  handlers() {
    const view = this.view;
    return {
      onSeat: (message) => this.onSeat(message),
      onPaused: (paused) => this.setPaused(paused),
      onHeader: (header, kit) => {
        if (view.model && view.model.header.start_time === header.start_time && view.model.header.seed === header.seed) return;
        try {
          view.setup(header, kit);
        } catch (err) {
          view.fail(String(err.message || err));
          return;
        }
        this.shown = null;
        this.feedLines = [];
        this.feedVersion += 1;
        view.hud.setMessage('waiting for the first frame…');
        view.hud.setConnection(this.connection || '');
      },
      onHistory: (history) => view.model && view.panels.setHistory(history),
      onFrame: (frame) => this.frameArrived(frame),
      onStats: (msg) => view.hud && view.hud.setStats(msg.teams, 'Decision time (live)'),
      onResult: (result) => this.resultArrived(result),
      onError: (message, fatal, what) => {
        if (fatal && what === 'seat') view.fail(`Cannot play this seat: ${message}. Start a new game from the lobby.`);
        else if (fatal) view.fail(`Match not found: ${message}`);
        else {
          console.warn('server:', message);
          view.toast(`server: ${message}`);
        }
      },
      onStatus: (status) => {
        if (this.result && status === 'ended') return; // keep "match over" and the replay link
        if (status === 'live' && this.connection && this.connection !== 'live' && this.connection !== 'connecting') {
          this.readPaused();
        }
        if (status === 'live' && this.controls) this.controls.resync();
        this.connection = status;
        if (view.hud) view.hud.setConnection(status);
        else $('connection').textContent = status;
      },
    };
  }

  /** A spectator's stream has no seat message. */
  onSeat() {}

  /** The view built its model, renderer, HUD and panels for a header. */
  onSetup() {}

  frameArrived(frame) {
    const view = this.view;
    if (!view.model) return;
    const now = performance.now();
    const cur = this.shown && this.shown.cur;
    if (cur && frame.tick <= cur.tick) {
      // The newest frame again (a reconnect): nothing new to blend or to list.
      if (frame.tick === cur.tick) this.shown.cur = frame;
      return;
    }
    if (cur) {
      const interval = now - this.arrivedAt;
      const nominal = 1000 / view.model.tps;
      // Blend over the measured frame interval (bounded), so bursts and stalls stay smooth.
      this.periodMs = clamp(0.7 * this.periodMs + 0.3 * interval, nominal * 0.5, nominal * 2);
    } else {
      this.periodMs = 1000 / view.model.tps;
    }
    this.shown = { prev: cur || null, cur: frame };
    this.arrivedAt = now;
    const events = frameEvents(frame);
    for (const e of events) this.events.push(e.tick === undefined ? { tick: frame.tick, ...e } : e);
    if (this.events.length > EVENTS_KEPT) this.events.splice(0, this.events.length - EVENTS_KEPT);
    view.panels.liveFrame(frame, events);
    const lines = describeEvents(view.model, frame.tick, events);
    if (lines.length) {
      this.feedLines = lines.reverse().concat(this.feedLines).slice(0, FEED_LINES);
      this.feedVersion += 1;
    }
    view.hud.setMessage(null);
  }

  resultArrived(result) {
    const view = this.view;
    if (!view.hud) return;
    this.result = result;
    // /watch/demo follows the server's demo: the next demo match starts a few seconds later.
    if (this.matchId === 'demo') setTimeout(() => window.location.reload(), 6000);
    view.hud.setBanner({ winner: result.winner, score: result.score, reason: result.end_reason });
    view.panels.setResult(result);
    if (result.stats && result.timing) {
      const teams = (result.timing.teams || []).map((t, i) => ({ ...t, faults: result.stats.teams?.[i]?.faults }));
      view.hud.setStats(teams, 'Decision time (match)');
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
    view.hud.setConnection('match over');
  }

  /** Late joiners learn the paused state from the match list (the stream only tells changes). */
  async readPaused() {
    try {
      const list = await fetchJSON('/api/matches');
      const match = (list.matches || []).find((m) => m.id === this.matchId);
      if (match && typeof match.paused === 'boolean' && match.paused !== this.paused) this.setPaused(match.paused);
    } catch (_) { /* the stream will tell */ }
  }

  setPaused(paused) {
    this.paused = paused;
    this.view.hook.paused = paused;
    const node = $('paused');
    node.hidden = !paused;
    node.textContent = this.pausedText();
    const button = $('btn-pause');
    if (button) button.textContent = paused ? 'resume' : 'pause';
  }

  pausedText() {
    return 'PAUSED by the player';
  }

  /** Only a player pauses. */
  togglePause() {
    this.view.toast('only the player can pause', 'info');
  }

  /** Arrow keys pan an RTS camera; true when the key was one. */
  key(e) {
    const view = this.view;
    if (!(view.model && view.model.view === 'squads' && view.renderer && view.renderer.camera)) return false;
    const pans = { ArrowLeft: [-PAN_PX, 0], ArrowRight: [PAN_PX, 0], ArrowUp: [0, -PAN_PX], ArrowDown: [0, PAN_PX] };
    const pan = pans[e.key];
    if (!pan) return false;
    view.pan(...pan);
    return true;
  }

  /** A live match cannot seek. */
  seek() {}

  /** The newest frame and the one before, blended over the frame interval. */
  pick(now) {
    if (!this.shown) return null;
    const alpha = this.shown.prev ? clamp((now - this.arrivedAt) / this.periodMs, 0, 1) : 1;
    return { prev: this.shown.prev, cur: this.shown.cur, alpha };
  }

  eventsAt(tick) {
    const frame = this.source.get(tick);
    return frame ? frameEvents(frame) : null;
  }

  feed() {
    return [this.feedLines, this.feedVersion];
  }

  tickDrawn() {}

  drawn() {}

  lastState(pick) {
    return this.source.newest ? this.source.newest.state : pick.cur.state;
  }
}

/** Playing a seat: the live stream with a seat, its controls, pausing and the spectator link. */
export class PlayMode extends LiveMode {
  constructor(view, matchId, token) {
    super(view, matchId, token);
    this.name = 'play';
    this.player = true;
    this.seat = null;
  }

  start() {
    $('btn-share').addEventListener('click', () => this.shareLink());
    $('btn-pause').addEventListener('click', () => this.togglePause());
    super.start();
  }

  onSeat(message) {
    this.seat = message.seat === 0 || message.seat === 1 ? message.seat : null;
    this.startPlaying();
  }

  onSetup() {
    this.startPlaying();
    if (this.controls) {
      $('mode-badge').textContent = 'PLAYING';
      $('mode-badge').className = 'badge live play';
    }
  }

  /** The seat is known and the header read: make the controls and the play panel. */
  startPlaying() {
    const view = this.view;
    if (!view.model || this.seat === null || (this.controls && this.controls.seat === this.seat)) return;
    const host = {
      model: view.model,
      send: (command) => this.send(command),
      toast: (text, kind) => view.toast(text, kind),
      frame: () => (this.shown ? this.shown.cur : null),
      inspect: (id) => { view.selected = id; },
      setManualCamera: () => view.setManualCamera(),
      get hits() { return view.hits; },
      get renderer() { return view.renderer; },
    };
    const Controls = CONTROLS[view.model.controls];
    this.controls = Controls ? new Controls(host, this.seat) : null;
    if (!this.controls) {
      view.fail(`there are no browser controls for ${view.model.game}`);
      return;
    }
    view.hook.seat = this.seat;
    const side = $('play-side');
    side.textContent = TEAM_NAMES[this.seat];
    side.style.color = TEAM_COLORS[this.seat];
    $('play-help').replaceChildren(...controlsHelp(view.model.controls).map(([keys, what]) => [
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
    view.canvas.classList.add(`play-${view.model.game}`);
  }

  /** Send a command of the seat; counts it, and says so when it cannot go out. */
  send(command) {
    const source = this.source;
    if (!source) return false;
    if (!source.send(command)) {
      this.view.toast(source.open ? 'too many commands: slow down a little' : 'not connected: the command was not sent');
      return false;
    }
    this.view.hook.sentCommands = source.sent;
    this.view.hook.lastCommand = command;
    return true;
  }

  togglePause() {
    if (this.seat === null) {
      super.togglePause();
      return;
    }
    this.send({ type: 'pause', paused: !this.paused });
  }

  pausedText() {
    return this.seat !== null ? 'PAUSED · P to resume' : super.pausedText();
  }

  shareLink() {
    const view = this.view;
    const url = `${location.origin}/watch/${encodeURIComponent(this.matchId)}`;
    const done = () => view.toast(`spectator link copied: ${url}`, 'info');
    const fallback = () => {
      const area = el('textarea', { readonly: true });
      area.value = url;
      document.body.append(area);
      area.select();
      let ok = false;
      try { ok = document.execCommand('copy'); } catch (_) { ok = false; }
      area.remove();
      if (ok) done();
      else view.toast(`copy this spectator link: ${url}`, 'info');
    };
    view.hook.shareLink = url;
    if (navigator.clipboard && window.isSecureContext) navigator.clipboard.writeText(url).then(done, fallback);
    else fallback();
  }
}
