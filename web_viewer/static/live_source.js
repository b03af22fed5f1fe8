// The frames of a live match, from /ws/watch/<id>: header, history (the timeline so far, right
// after the header), frame, stats, result, error messages.
// With a seat token it is a player's connection, /ws/play/<id>?token=...: the same stream after
// a first `seat` message, plus `send(command)`.  Both get `paused` messages.
//
// Keeps the newest frames (a short history for fading effects); reconnects when the socket drops
// until the match has ended or the server says it does not know the match (or the seat).

import { wsUrl } from './common.js';

const KEEP_FRAMES = 64;
const PING_EVERY_MS = 15000;
// The server closes a player's connection after 300 messages in 20 s; stay well below.
const SEND_WINDOW_MS = 20000;
const SEND_LIMIT = 270;

export class LiveSource {
  constructor(matchId, handlers, token = null) {
    this.mode = 'live';
    this.matchId = matchId;
    this.token = token;
    this.handlers = handlers;
    this.sentAt = []; // when the messages of the last SEND_WINDOW_MS went out
    this.sent = 0; // commands sent (pings not counted)
    this.header = null;
    this.kit = null;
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
    const id = encodeURIComponent(this.matchId);
    const path = this.token === null ? `/ws/watch/${id}` : `/ws/play/${id}?token=${encodeURIComponent(this.token)}`;
    const socket = new WebSocket(wsUrl(path));
    this.socket = socket;
    socket.addEventListener('open', () => {
      this.retryMs = 500;
      this.handlers.onStatus?.('live');
      clearInterval(this.pingTimer);
      this.pingTimer = setInterval(() => {
        if (socket.readyState === WebSocket.OPEN && this.allowSend()) socket.send(JSON.stringify({ type: 'ping' }));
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
      if (event.code === 4403 && !this.result) {
        this.stopped = true;
        this.handlers.onError?.(event.reason || 'no such seat', true, 'seat');
        this.handlers.onStatus?.('no seat');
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
        this.kit = message.kit || null; // the game kit's client model, sent beside the header
        this.handlers.onHeader?.(message.header, this.kit);
        break;
      case 'history':
        this.handlers.onHistory?.(message.history);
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
      case 'seat':
        this.handlers.onSeat?.(message);
        break;
      case 'paused':
        this.handlers.onPaused?.(Boolean(message.paused));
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
      return { tick, actions: [], events: [], state: initial.state, hash: initial.hash, win_prob: initial.win_prob };
    }
    return null;
  }

  /** Whether one more message fits the rate limit (and counts it if so). */
  allowSend() {
    const now = performance.now();
    while (this.sentAt.length && now - this.sentAt[0] > SEND_WINDOW_MS) this.sentAt.shift();
    if (this.sentAt.length >= SEND_LIMIT) return false;
    this.sentAt.push(now);
    return true;
  }

  /** Send a command over a player's connection; false when not connected or over the rate limit
   * (the caller decides whether to retry). */
  send(command) {
    const socket = this.socket;
    if (this.token === null || !socket || socket.readyState !== WebSocket.OPEN) return false;
    if (!this.allowSend()) return false;
    socket.send(JSON.stringify(command));
    this.sent += 1;
    return true;
  }

  /** Whether `send` could go out now. */
  get open() {
    return Boolean(this.socket && this.socket.readyState === WebSocket.OPEN);
  }

  close() {
    this.stopped = true;
    clearInterval(this.pingTimer);
    if (this.socket) this.socket.close();
  }
}
