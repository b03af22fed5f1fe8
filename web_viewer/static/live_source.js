// The frames of a live match, from /ws/watch/<id>: header, frame, stats, result, error messages.
//
// Keeps the newest frames (a short history for fading effects); reconnects when the socket drops
// until the match has ended or the server says it does not know the match.

import { wsUrl } from './common.js';

const KEEP_FRAMES = 64;
const PING_EVERY_MS = 15000;

export class LiveSource {
  constructor(matchId, handlers) {
    this.mode = 'live';
    this.matchId = matchId;
    this.handlers = handlers;
    this.header = null;
    this.result = null;
    this.frames = new Map();
    this.newest = null;
    this.stopped = false;
    this.retryMs = 500;
    this.socket = null;
    this.pingTimer = null;
  }

  connect() {
    if (this.stopped) return;
    this.handlers.onStatus?.('connecting');
    const socket = new WebSocket(wsUrl(`/ws/watch/${encodeURIComponent(this.matchId)}`));
    this.socket = socket;
    socket.addEventListener('open', () => {
      this.retryMs = 500;
      this.handlers.onStatus?.('live');
      clearInterval(this.pingTimer);
      this.pingTimer = setInterval(() => {
        if (socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify({ type: 'ping' }));
      }, PING_EVERY_MS);
    });
    socket.addEventListener('message', (event) => {
      let message;
      try {
        message = JSON.parse(event.data);
      } catch (_) {
        return;
      }
      this.receive(message);
    });
    socket.addEventListener('close', (event) => {
      clearInterval(this.pingTimer);
      if (this.socket !== socket) return;
      if (event.code === 4404) {
        this.stopped = true;
        this.handlers.onError?.(event.reason || 'no such match', true);
        this.handlers.onStatus?.('not found');
        return;
      }
      if (this.result || this.stopped) {
        this.handlers.onStatus?.('ended');
        return;
      }
      this.handlers.onStatus?.('reconnecting');
      setTimeout(() => this.connect(), this.retryMs);
      this.retryMs = Math.min(this.retryMs * 2, 5000);
    });
  }

  receive(message) {
    switch (message.type) {
      case 'header':
        this.header = message.header;
        this.handlers.onHeader?.(message.header);
        break;
      case 'frame': {
        const frame = message.frame;
        if (!frame || typeof frame.tick !== 'number') return;
        if (this.newest && frame.tick <= this.newest.tick && !this.frames.has(frame.tick)) {
          // An older frame after a reconnect: start the history over.
          this.frames.clear();
        }
        this.frames.set(frame.tick, frame);
        if (!this.newest || frame.tick >= this.newest.tick) this.newest = frame;
        while (this.frames.size > KEEP_FRAMES) this.frames.delete(this.frames.keys().next().value);
        this.handlers.onFrame?.(frame);
        break;
      }
      case 'stats':
        this.handlers.onStats?.(message);
        break;
      case 'result':
        this.result = message.result;
        this.handlers.onResult?.(message.result);
        break;
      case 'error':
        this.handlers.onError?.(message.message || 'error', false);
        break;
      default:
        break;
    }
  }

  /** The frame of a tick, when it is still kept; the header's initial state for the first tick. */
  get(tick) {
    const frame = this.frames.get(tick);
    if (frame) return frame;
    const initial = this.header && this.header.initial;
    if (initial && initial.state && initial.state.tick === tick) {
      return { tick, actions: [], events: [], state: initial.state, hash: initial.hash };
    }
    return null;
  }

  close() {
    this.stopped = true;
    clearInterval(this.pingTimer);
    if (this.socket) this.socket.close();
  }
}
