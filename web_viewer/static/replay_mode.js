// The view's replay mode (/replay/<file>?tick=T&speed=S): a playback cursor over the frames of
// ReplaySource, the transport (play/pause, step, speed, scrub bar, jumps to kills and goals) and
// the URL that keeps the shown tick.  One of the view's modes (the interface: view.js).

import { clamp, fetchJSON, TEAM_COLORS } from './common.js';
import { describeEvents } from './events.js';
import { markSide } from './panels.js';
import { ReplaySource } from './replay_source.js';

const $ = (id) => document.getElementById(id);
const FEED_LINES = 80;
const SPEEDS = [0.25, 0.5, 1, 2, 4, 8, 16];
const ICON_PLAY = '<svg viewBox="0 0 16 16" width="16" height="16"><path d="M4 2l10 6-10 6z" fill="currentColor"/></svg>';
const ICON_PAUSE = '<svg viewBox="0 0 16 16" width="16" height="16"><path d="M3 2h4v12H3zM9 2h4v12H9z" fill="currentColor"/></svg>';

export class ReplayMode {
  constructor(view, file) {
    this.view = view;
    this.file = file;
    this.name = 'replay';
    this.kind = 'replay';
    this.canSeek = true;
    this.player = false;
    this.keepsBanner = false; // the banner follows the cursor: it shows on the final frame only
    this.controls = null;
    this.events = [];
    this.source = null;
    this.pos = 0;
    this.playing = false;
    this.speed = 1;
    this.lastJumpAt = 0;
    this.lastNow = null;
    this.shown = null;
    this.buffering = false;
    this.prefetchedAt = null;
    this.feedVersion = 0;
  }

  async start() {
    const view = this.view;
    $('mode-badge').textContent = 'REPLAY';
    $('mode-badge').className = 'badge replay';
    const source = new ReplaySource(this.file);
    this.source = source;
    try {
      await source.open();
      view.setup(source.header, source.kit);
    } catch (err) {
      view.fail(`Cannot open the replay ${this.file}: ${err.message || err}`);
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
    view.panels.reserveTimeline();
    view.hud.setMessage('loading frames…');
    if (source.result) {
      const r = source.result;
      const teams = (r.timing?.teams || []).map((t, i) => ({ ...t, faults: r.stats?.teams?.[i]?.faults }));
      view.hud.setStats(teams.length ? teams : null, 'Decision time (match)');
    }
    source.ensure(Math.floor(this.pos), 200).catch(() => {});
    const [, summary] = await Promise.all([source.loadEvents(), this.loadSummary()]);
    view.panels.setReplay(summary, source.firstTick, source.lastTick, source.events);
    this.drawScrubMarks();
    this.feedVersion += 1;
  }

  /** The view built its model and panels for the header. */
  onSetup() {}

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
    const params = new URLSearchParams(location.search);
    params.set('tick', String(Math.floor(this.pos)));
    const url = `${location.pathname}?${params.toString()}${location.hash}`;
    if (url !== `${location.pathname}${location.search}${location.hash}`) history.replaceState(null, '', url);
  }

  togglePlay(force) {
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
    const source = this.source;
    this.pos = clamp(Math.round(tick), source.firstTick, source.lastTick);
    source.ensure(this.pos, 200).catch(() => {});
    this.writeUrl();
    this.updateControls();
  }

  step(delta) {
    this.playing = false;
    this.seek(Math.floor(this.pos) + delta);
  }

  jump(direction) {
    const ticks = this.source.jumpTicks();
    const hook = this.view.hook;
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

  /** The transport's keys; true when the key was one. */
  key(e) {
    if (!this.source || !this.view.model) return false;
    switch (e.key) {
      case ' ':
      case 'k':
        this.togglePlay();
        return true;
      case 'ArrowLeft':
        this.step(e.shiftKey ? -10 : -1);
        return true;
      case 'ArrowRight':
        this.step(e.shiftKey ? 10 : 1);
        return true;
      case 'PageUp':
      case '[':
        this.jump(-1);
        return true;
      case 'PageDown':
      case ']':
        this.jump(1);
        return true;
      case 'Home':
        this.seek(this.source.firstTick);
        return true;
      case 'End':
        this.seek(this.source.lastTick);
        return true;
      case '+':
      case '=':
      case '-': {
        const i = SPEEDS.indexOf(this.speed);
        this.speed = SPEEDS[clamp(i + (e.key === '-' ? -1 : 1), 0, SPEEDS.length - 1)];
        $('speed').value = String(this.speed);
        return true;
      }
      default:
        return false;
    }
  }

  /** The frames to draw now and the blend between them: the cursor, moved on while playing. */
  pick(now) {
    const source = this.source;
    const model = this.view.model;
    if (!source || !model) return null;
    const dt = this.lastNow === null ? 0 : Math.min(now - this.lastNow, 250);
    this.lastNow = now;
    if (this.playing) {
      const next = Math.min(this.pos + (dt / 1000) * model.tps * this.speed, source.lastTick);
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
      const ahead = Math.ceil(model.tps * this.speed * 15);
      source.ensure(tick, ahead).catch(() => {});
    }
    const prev = source.get(tick - 1);
    const alpha = this.playing && prev ? this.pos - tick : 1;
    this.shown = { prev, cur };
    return { prev, cur, alpha };
  }

  eventsAt(tick) {
    return this.source.eventsAt(tick);
  }

  /** The feed at a tick and its key: walk back through the loaded frames, beyond them the event index. */
  feed(tick) {
    const source = this.source;
    const lines = [];
    let t = tick;
    const floor = Math.max(source.firstTick, tick - 2000);
    while (t >= floor && lines.length < FEED_LINES) {
      const events = source.eventsAt(t);
      if (events.length) lines.push(...describeEvents(this.view.model, t, events).reverse());
      t -= 1;
    }
    return [lines.slice(0, FEED_LINES), `${tick}|${this.feedVersion}|${source.frames.size}`];
  }

  /** A new tick is on screen: its decision times, and the summary when it is the last. */
  tickDrawn(tick, frame) {
    const view = this.view;
    view.hud.setMessage(null);
    if (Array.isArray(frame.decision_ms)) {
      const r = this.source.result;
      const teams = (r?.timing?.teams || [{}, {}]).map((t, i) => ({ ...t, faults: r?.stats?.teams?.[i]?.faults }));
      view.hud.setStats(teams, 'Decision time', frame.decision_ms);
    }
    view.panels.atEnd(tick >= this.source.lastTick);
  }

  /** After every drawn animation frame. */
  drawn(pick) {
    this.updateControls();
    $('stage').classList.toggle('buffering', Boolean(this.buffering || pick.stale));
  }

  lastState(pick) {
    return pick.cur.state;
  }
}
