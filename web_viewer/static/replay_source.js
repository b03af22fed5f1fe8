// The frames of a recorded match, from /api/replays/<file>: the header and result at once, the
// frames in chunks on demand (at most 1,000 a request), the events worth jumping to.

import { fetchJSON } from './common.js';
import { jumpKinds } from './events.js';

const CHUNK = 500;
const KEEP_CHUNKS = 16;

export class ReplaySource {
  constructor(file) {
    this.mode = 'replay';
    this.file = file;
    this.base = `/api/replays/${encodeURIComponent(file)}`;
    this.header = null;
    this.kit = null;
    this.result = null;
    this.frames = new Map();
    this.chunks = new Map(); // chunk index -> a Promise (loading) | 'loaded' | {failedAt}
    this.error = null;
    this.firstTick = 0;
    this.lastTick = 0;
    this.events = []; // the jump-worthy events: [{tick, type, ...}] by tick
    this.eventTicks = []; // unique ticks of the events worth jumping to (`jumpKinds`), ascending
    this.jumpKinds = new Set();
    this.eventsByTick = new Map();
    this.eventsLoaded = false;
    this.onLoaded = null;
  }

  async open() {
    const meta = await fetchJSON(this.base);
    this.header = meta.header;
    this.kit = meta.kit || null; // the game kit's client model
    this.jumpKinds = jumpKinds(this.kit);
    this.result = meta.result || null;
    const initialTick = meta.header?.initial?.state?.tick ?? 0;
    const first = Number.isFinite(meta.first_tick) ? meta.first_tick : initialTick;
    this.firstTick = Math.min(first, initialTick);
    const last = Number.isFinite(meta.ticks) ? meta.ticks : (this.result?.ticks ?? this.firstTick);
    this.lastTick = Math.max(this.firstTick, last);
    return meta;
  }

  async loadEvents() {
    try {
      const body = await fetchJSON(`${this.base}/events`);
      this.setEvents(body.events || []);
    } catch (err) {
      // Without the index, jumps use whatever frames are loaded.
      console.warn('replay events:', err);
      this.eventsLoaded = false;
    }
  }

  setEvents(events) {
    this.events = events.filter((e) => typeof e.tick === 'number').sort((a, b) => a.tick - b.tick);
    this.eventsByTick = new Map();
    for (const e of this.events) {
      if (!this.eventsByTick.has(e.tick)) this.eventsByTick.set(e.tick, []);
      this.eventsByTick.get(e.tick).push(e);
    }
    this.eventTicks = [...new Set(this.events.filter((e) => this.jumpKinds.has(e.type)).map((e) => e.tick))];
    this.eventsLoaded = true;
  }

  /** The ticks of kills and goals: from the index, or else from the frames loaded so far. */
  jumpTicks() {
    if (this.eventsLoaded) return this.eventTicks;
    const ticks = [];
    for (const [tick, frame] of this.frames) {
      if ((frame.events || []).some((e) => this.jumpKinds.has(e.type))) ticks.push(tick);
    }
    return ticks.sort((a, b) => a - b);
  }

  /** The events of a tick: the frame's own when loaded, else the index's. */
  eventsAt(tick) {
    const frame = this.frames.get(tick);
    if (frame) return frame.events || [];
    return this.eventsByTick.get(tick) || [];
  }

  chunkOf(tick) {
    return Math.floor((tick - this.firstTick) / CHUNK);
  }

  get(tick) {
    const frame = this.frames.get(tick);
    if (frame) return frame;
    const initial = this.header && this.header.initial;
    if (initial && initial.state && initial.state.tick === tick) {
      const synthetic = { tick, actions: [], events: [], state: initial.state, hash: initial.hash, win_prob: initial.win_prob };
      this.frames.set(tick, synthetic);
      return synthetic;
    }
    return null;
  }

  has(tick) {
    return this.get(tick) !== null;
  }

  /** Make sure the frames around `tick` (and `ahead` ticks on) are loaded or loading. */
  ensure(tick, ahead = 0) {
    const first = this.chunkOf(Math.max(this.firstTick, tick - 1));
    const last = this.chunkOf(Math.min(this.lastTick, tick + ahead));
    const pending = [];
    for (let c = first; c <= last; c += 1) pending.push(this.loadChunk(c));
    this.evict(this.chunkOf(tick));
    return Promise.all(pending);
  }

  loadChunk(c) {
    const state = this.chunks.get(c);
    if (state === 'loaded') return Promise.resolve();
    if (state instanceof Promise) return state;
    if (state && state.failedAt && Date.now() - state.failedAt < 2000) return Promise.resolve();
    const from = this.firstTick + c * CHUNK;
    const to = Math.min(this.lastTick, from + CHUNK - 1);
    if (from > this.lastTick) return Promise.resolve();
    const promise = fetchJSON(`${this.base}/frames?from=${from}&to=${to}`)
      .then((body) => {
        for (const frame of body.frames || []) this.frames.set(frame.tick, frame);
        this.chunks.set(c, 'loaded');
        this.error = null;
        this.onLoaded?.(c);
      })
      .catch((err) => {
        console.warn('replay frames', from, to, err);
        this.chunks.set(c, { failedAt: Date.now() });
        this.error = String(err.message || err);
      });
    this.chunks.set(c, promise);
    return promise;
  }

  evict(around) {
    const loaded = [...this.chunks.entries()].filter(([, s]) => s === 'loaded').map(([c]) => c);
    if (loaded.length <= KEEP_CHUNKS) return;
    loaded.sort((a, b) => Math.abs(b - around) - Math.abs(a - around));
    for (const c of loaded.slice(0, loaded.length - KEEP_CHUNKS)) {
      const from = this.firstTick + c * CHUNK;
      for (let t = from; t < from + CHUNK; t += 1) this.frames.delete(t);
      this.chunks.delete(c);
    }
  }
}
