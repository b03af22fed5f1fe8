// The spectator's win-probability panels: the bar in the HUD, the timeline under the scrub bar,
// the turning points and the end-of-match summary.
//
// They show what the server sends: each frame's `win_prob` (team 0's probability; absent for old
// replays and custom scenarios), a match's summary (`result.summary` at the end of a live match,
// `GET /api/replays/<file>/summary` for a replay: arena/match/summary.py) and the replay's
// timeline.  The second series of the timeline is the game kit's score (`score_label` names it)
// and the marks are the kit's jump events (kills, goals); the summary's tables are drawn from
// whatever the game's stats module reports, so no code here knows a game by name.

import { TEAM_COLORS, TEAM_COLORS_DIM, TEAM_NAMES, clamp, el, probability, unitName } from './common.js';
import { describeEvents } from './events.js';

const $ = (id) => document.getElementById(id);
const TIMELINE_PAD_PX = 8;
/** The scrub bar's marks sit this far inside its box (style.css `.scrub-marks`): the timeline's ticks line up with them. */
const SCRUB_INSET_PX = 8;
const MARK_PX = 6;

/** The side a mark is coloured by: a death by the killing side (the other team), else the event's team. */
export function markSide(event) {
  const side = event.type === 'death' ? 1 - event.team : event.team;
  return side === 0 || side === 1 ? side : null;
}

/**
 * The score of a tick's state data as the game kit's default `score` reads it (arena/games/kit.py
 * `GameKit.score`): its `score` pair, else the units alive by `hp`.  The live timeline uses it;
 * a replay's timeline has the server's figures.
 */
export function stateScore(state, unitTeams) {
  if (!state) return null;
  if (Array.isArray(state.score) && state.score.length === 2) return [Number(state.score[0]), Number(state.score[1])];
  if (Array.isArray(state.hp)) {
    const alive = [0, 0];
    state.hp.forEach((hp, i) => {
      const team = unitTeams[i];
      if (hp > 0 && (team === 0 || team === 1)) alive[team] += 1;
    });
    return alive;
  }
  return null;
}

const percent = (p) => `${Math.round(100 * p)}%`;

/** The HUD's bar: team 0's share in its colour, team 1's in the other; hidden without a figure. */
export class WinProbBar {
  constructor(node) {
    this.node = node;
    this.p = undefined;
    this.fill = el('span', { class: 'wp-fill' });
    this.fill.style.background = TEAM_COLORS[0];
    this.labels = [el('span', { class: 'wp-label t0' }), el('span', { class: 'wp-label t1' })];
    const track = el('span', { class: 'wp-track' }, this.fill);
    track.style.background = TEAM_COLORS[1];
    node.replaceChildren(el('h3', {}, 'Win probability'), track, el('div', { class: 'wp-labels' }, this.labels));
    this.set(null);
  }

  /** Show team 0's probability `p` (null or not a probability: hide the bar). */
  set(value) {
    const p = probability(value);
    if (p === this.p) return;
    this.p = p;
    if (p === null) {
      this.node.hidden = true;
      delete this.node.dataset.p;
      return;
    }
    this.node.hidden = false;
    this.node.dataset.p = String(p);
    this.fill.style.width = `${100 * p}%`;
    this.labels[0].textContent = `${TEAM_NAMES[0]} ${percent(p)}`;
    this.labels[1].textContent = `${percent(1 - p)} ${TEAM_NAMES[1]}`;
  }
}

/**
 * The timeline: team 0's win probability over the ticks (the line, its lead shaded in the
 * leading team's colour), each team's score (thin lines, scaled to the largest), the kills or
 * goals marked along the top and the shown tick as a cursor.  A click calls `onSeek(tick)`.
 */
export class Timeline {
  constructor(canvas, { onSeek = null, scoreLabel = '', alignTo = null } = {}) {
    this.canvas = canvas;
    this.alignTo = alignTo; // the scrub bar's box, when shown: the timeline's ticks stand under its own
    this.x0 = TIMELINE_PAD_PX; // the first and the last tick's x, in CSS px from the canvas's left
    this.x1 = TIMELINE_PAD_PX + 1;
    this.onSeek = onSeek;
    this.scoreLabel = scoreLabel || 'score';
    this.first = 0;
    this.last = 1;
    this.ticks = [];
    this.probs = [];
    this.scores = [];
    this.marks = [];
    this.cursor = null;
    this.dirty = true;
    this.drawnSize = '';
    // A property, not a listener: a view that meets a new match's header makes a new timeline.
    canvas.onclick = (e) => this.click(e);
  }

  /** The span of ticks the width shows. */
  setSpan(first, last) {
    this.first = first;
    this.last = Math.max(first + 1, last);
    this.dirty = true;
  }

  /** All points at once (a replay): `ticks`, `win_prob` (null where absent) and `score` pairs. */
  setSeries(ticks, probs, scores) {
    this.ticks = ticks.slice();
    this.probs = ticks.map((_, i) => probability(probs?.[i]));
    this.scores = ticks.map((_, i) => (Array.isArray(scores?.[i]) ? scores[i] : null));
    this.dirty = true;
  }

  /** One more point (a live frame); ticks at or before the newest are ignored. */
  push(tick, p, score) {
    if (this.ticks.length && tick <= this.ticks[this.ticks.length - 1]) return;
    this.ticks.push(tick);
    this.probs.push(probability(p));
    this.scores.push(Array.isArray(score) ? score : null);
    if (tick > this.last) this.last = tick;
    this.dirty = true;
  }

  /**
   * A live match's points and marks up to tick `covered` (a history the server sent): they replace
   * those the timeline had up to it, so a reconnect's history doubles none; later ones stay.
   */
  mergeHistory(ticks, probs, scores, marks, covered) {
    const later = this.ticks.findIndex((tick) => tick > covered);
    const from = later < 0 ? this.ticks.length : later;
    this.ticks = ticks.concat(this.ticks.slice(from));
    this.probs = ticks.map((_, i) => probability(probs?.[i])).concat(this.probs.slice(from));
    this.scores = ticks.map((_, i) => (Array.isArray(scores?.[i]) ? scores[i] : null)).concat(this.scores.slice(from));
    this.marks = marks.concat(this.marks.filter((mark) => mark.tick > covered));
    this.last = Math.max(this.last, this.ticks[this.ticks.length - 1]);
    this.dirty = true;
  }

  /** Whether every point's tick is later than the one before (none doubled). */
  get increasing() {
    return this.ticks.every((tick, i) => i === 0 || tick > this.ticks[i - 1]);
  }

  /** The marks: [{tick, side}] (side 0, 1 or null). */
  setMarks(marks) {
    this.marks = marks.slice();
    this.dirty = true;
  }

  addMark(mark) {
    this.marks.push(mark);
    this.dirty = true;
  }

  setCursor(tick) {
    if (tick === this.cursor) return;
    this.cursor = tick;
    this.dirty = true;
  }

  get hasProbability() {
    return this.probs.some((p) => p !== null);
  }

  /** The x (CSS px from the canvas's left) of a tick, and back. */
  xOf(tick) {
    return this.x0 + ((tick - this.first) / (this.last - this.first)) * (this.x1 - this.x0);
  }

  tickAt(x) {
    const f = clamp((x - this.x0) / Math.max(1, this.x1 - this.x0), 0, 1);
    return Math.round(this.first + f * (this.last - this.first));
  }

  click(e) {
    if (!this.onSeek) return;
    const rect = this.canvas.getBoundingClientRect();
    this.onSeek(this.tickAt(e.clientX - rect.left));
  }

  /** Where the first and the last tick stand: under the scrub bar's ends when it shows, else the canvas's. */
  span(w) {
    const box = this.alignTo;
    if (box && box.offsetParent !== null) {
      const own = this.canvas.getBoundingClientRect();
      const rect = box.getBoundingClientRect();
      const x0 = Math.round(rect.left - own.left + SCRUB_INSET_PX);
      const x1 = Math.round(rect.right - own.left - SCRUB_INSET_PX);
      if (x0 >= 0 && x1 <= w && x1 > x0) return [x0, x1];
    }
    return [TIMELINE_PAD_PX, Math.max(TIMELINE_PAD_PX + 1, w - TIMELINE_PAD_PX)];
  }

  /** Redraw when something changed (call once per animation frame). */
  draw() {
    const canvas = this.canvas;
    const w = canvas.clientWidth;
    const h = canvas.clientHeight;
    const [x0, x1] = this.span(w);
    const size = `${w}x${h}x${window.devicePixelRatio || 1}x${x0}x${x1}`;
    if ((!this.dirty && size === this.drawnSize) || w === 0 || h === 0) return;
    this.dirty = false;
    this.drawnSize = size;
    this.x0 = x0;
    this.x1 = x1;
    const dpr = window.devicePixelRatio || 1;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr);
      canvas.height = Math.round(h * dpr);
    }
    const ctx = canvas.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    const top = MARK_PX + 3;
    const bottom = h - 3;
    const y = (p) => bottom - p * (bottom - top);
    ctx.strokeStyle = 'rgba(255,255,255,0.18)';
    ctx.setLineDash([3, 4]);
    ctx.beginPath();
    ctx.moveTo(this.x0, y(0.5));
    ctx.lineTo(this.x1, y(0.5));
    ctx.stroke();
    ctx.setLineDash([]);
    this.drawScores(ctx, y);
    if (this.hasProbability) this.drawProbability(ctx, y);
    for (const mark of this.marks) {
      const x = this.xOf(mark.tick);
      ctx.fillStyle = mark.side === 0 || mark.side === 1 ? TEAM_COLORS[mark.side] : '#d9dee6';
      ctx.beginPath();
      ctx.moveTo(x - MARK_PX / 2, 1);
      ctx.lineTo(x + MARK_PX / 2, 1);
      ctx.lineTo(x, MARK_PX + 1);
      ctx.fill();
    }
    if (this.cursor !== null) {
      const x = this.xOf(this.cursor);
      ctx.strokeStyle = '#f2c14e';
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.moveTo(x, 0);
      ctx.lineTo(x, h);
      ctx.stroke();
      ctx.lineWidth = 1;
    }
    ctx.fillStyle = '#8390a2';
    ctx.font = '10px system-ui, sans-serif';
    ctx.textBaseline = 'bottom';
    const legend = [this.hasProbability ? `${TEAM_NAMES[0]} win probability` : null, this.scoreLabel].filter(Boolean).join(' · ');
    ctx.fillText(legend, this.x0 + 2, h - 2);
  }

  drawProbability(ctx, y) {
    const mid = y(0.5);
    // The lead, shaded in the leading side's colour: above the midline team 0, below team 1.
    for (let i = 1; i < this.ticks.length; i += 1) {
      const a = this.probs[i - 1];
      const b = this.probs[i];
      if (a === null || b === null) continue;
      const x0 = this.xOf(this.ticks[i - 1]);
      const x1 = this.xOf(this.ticks[i]);
      ctx.fillStyle = (a + b) / 2 >= 0.5 ? TEAM_COLORS_DIM[0] : TEAM_COLORS_DIM[1];
      ctx.beginPath();
      ctx.moveTo(x0, mid);
      ctx.lineTo(x0, y(a));
      ctx.lineTo(x1, y(b));
      ctx.lineTo(x1, mid);
      ctx.fill();
    }
    ctx.strokeStyle = '#e8ecf2';
    ctx.lineWidth = 1.5;
    ctx.beginPath();
    let drawing = false;
    this.ticks.forEach((tick, i) => {
      const p = this.probs[i];
      if (p === null) { drawing = false; return; }
      if (drawing) ctx.lineTo(this.xOf(tick), y(p));
      else ctx.moveTo(this.xOf(tick), y(p));
      drawing = true;
    });
    ctx.stroke();
    ctx.lineWidth = 1;
  }

  drawScores(ctx, y) {
    let most = 1;
    for (const s of this.scores) if (s) most = Math.max(most, s[0], s[1]);
    for (const team of [0, 1]) {
      ctx.strokeStyle = TEAM_COLORS[team];
      ctx.globalAlpha = 0.75;
      ctx.beginPath();
      let drawing = false;
      let lastY = 0;
      this.ticks.forEach((tick, i) => {
        const s = this.scores[i];
        if (!s) { drawing = false; return; }
        const x = this.xOf(tick);
        const at = y(s[team] / most);
        if (drawing) {
          ctx.lineTo(x, lastY); // a step: the score holds until it changes
          ctx.lineTo(x, at);
        } else ctx.moveTo(x, at);
        lastY = at;
        drawing = true;
      });
      ctx.stroke();
      ctx.globalAlpha = 1;
    }
  }
}

/** The turning points as jumps: [{tick, from_tick, before, after, swing, events}], biggest first. */
export function renderTurningPoints(node, model, points, onJump) {
  const list = node.querySelector('ol') || node.appendChild(el('ol', { class: 'tp-list' }));
  if (!Array.isArray(points)) {
    node.hidden = true;
    list.replaceChildren();
    return;
  }
  node.hidden = false;
  if (points.length === 0) {
    list.replaceChildren(el('li', { class: 'muted' }, 'no large swings'));
    return;
  }
  const ordered = [...points].sort((a, b) => a.tick - b.tick);
  list.replaceChildren(...ordered.map((point) => {
    const side = point.swing >= 0 ? 0 : 1;
    const what = describeEvents(model, point.tick, point.events || []).map((line) => line.text).join('; ');
    const button = el('button', {
      type: 'button',
      class: 'tp-jump',
      dataset: { tick: String(point.tick) },
      title: onJump ? `jump to tick ${point.tick}` : 'open the replay to jump',
      disabled: !onJump,
      onclick: (e) => {
        e.currentTarget.blur(); // the keys belong to the replay's controls
        if (onJump) onJump(point.tick);
      },
    }, `tick ${point.tick}`);
    return el('li', { class: `tp side${side}` }, button, ' ',
      el('span', { class: `t${side}` }, `${TEAM_NAMES[0]} ${percent(point.before)} → ${percent(point.after)}`),
      what ? el('span', { class: 'tp-what muted' }, ` · ${what}`) : null);
  }));
}

/** A statistic's value as text; the name says the unit: `*_rate` a share, `*_pct` a percentage. */
function statText(key, value) {
  if (value === null || value === undefined) return '–';
  if (typeof value === 'boolean') return value ? 'yes' : 'no';
  if (typeof value === 'number') {
    if (key.endsWith('_rate')) return percent(value);
    if (key.endsWith('_pct')) return `${value}%`;
    return Number.isInteger(value) ? String(value) : value.toFixed(2);
  }
  return String(value).replace(/_/g, ' ');
}

const heading = (key) => key.replace(/_pct$/, ' %').replace(/_/g, ' ');

/** Rows of one kind ({unit, team, ...} or {team, ...}) as a table; `name` labels a row. */
function statsTable(rows, name) {
  const keys = [];
  for (const row of rows) for (const key of Object.keys(row)) if (key !== 'unit' && key !== 'team' && !keys.includes(key)) keys.push(key);
  return el('table', { class: 'stats-table' },
    el('thead', {}, el('tr', {}, el('th', {}, ''), keys.map((k) => el('th', {}, heading(k))))),
    el('tbody', {}, rows.map((row) => el('tr', { class: row.team === 0 || row.team === 1 ? `side${row.team}` : '' },
      el('th', {}, name(row)), keys.map((k) => el('td', {}, statText(k, row[k])))))));
}

/** The teams' figures with the teams as columns (they fit beside each other). */
function teamsTable(teams) {
  const keys = [];
  for (const row of teams) for (const key of Object.keys(row)) if (key !== 'team' && !keys.includes(key)) keys.push(key);
  return el('table', { class: 'stats-table teams' },
    el('thead', {}, el('tr', {}, el('th', {}, ''), teams.map((t) => el('th', { class: `t${t.team}` }, TEAM_NAMES[t.team] ?? `team ${t.team}`)))),
    el('tbody', {}, keys.map((k) => el('tr', {}, el('th', {}, heading(k)), teams.map((t) => el('td', {}, statText(k, t[k])))))));
}

/**
 * The end-of-match summary, from a summary's `stats` ({units: [...], teams: [...], ...: a game's
 * stats module's lists}): the teams side by side, then each other list as a table.  A game
 * without statistics says so.
 */
export function renderSummary(node, model, summary) {
  const body = node.querySelector('.summary-body');
  const stats = summary && summary.stats;
  if (!stats || typeof stats !== 'object') {
    body.replaceChildren(el('p', { class: 'muted' }, 'this game reports no statistics'));
    return;
  }
  const parts = [];
  if (Array.isArray(stats.teams)) parts.push(el('h4', {}, 'teams'), teamsTable(stats.teams));
  for (const [key, rows] of Object.entries(stats)) {
    if (key === 'teams' || !Array.isArray(rows) || !rows.length || typeof rows[0] !== 'object') continue;
    const name = key === 'units'
      ? (row) => [el('span', { class: 'swatch', style: `background:${TEAM_COLORS[row.team] || '#888'}` }), unitName(model, row.unit)]
      : (row) => String(row.name ?? row.unit ?? row.team ?? '');
    parts.push(el('h4', {}, heading(key)), el('div', { class: 'table-scroll' }, statsTable(rows, name)));
  }
  body.replaceChildren(...parts);
}

/**
 * The panels of one view, fed by it: `frame` for the drawn frame, `liveFrame` for each arriving
 * one, `setResult` at a live match's end, `setReplay` with the summary endpoint's answer.
 * `onSeek` is null while live (the timeline and the turning points cannot seek then).  A player
 * (`player`) sees neither the bar nor the timeline before the match ends: the probability is the
 * spectators' information, as it is for bots unless a match allows them it.
 */
export class Panels {
  constructor(model, { onSeek = null, player = false } = {}) {
    this.model = model;
    this.onSeek = onSeek;
    this.withheld = player;
    this.lastProb = null;
    this.bar = new WinProbBar($('win-prob'));
    this.timeline = new Timeline($('timeline'), { onSeek, scoreLabel: model.kit.score_label, alignTo: $('scrub-wrap') });
    this.jumpKinds = new Set(model.kit.jumps || []);
    this.summary = null;
    this.summaryKey = null;
    this.coveredTick = -Infinity; // the newest tick a live history covered: frames up to it are in
    $('timeline-bar').hidden = true;
    renderTurningPoints($('turning-points'), model, null, null);
    $('summary-panel').hidden = true;
    $('btn-summary').hidden = true;
    $('btn-summary').onclick = () => this.showSummary(!this.summaryOpen);
    $('summary-close').onclick = () => this.showSummary(false);
  }

  get summaryOpen() {
    return !$('summary-panel').hidden;
  }

  /** The drawn frame: the bar shows its probability, the timeline's cursor its tick. */
  frame(frame) {
    this.lastProb = frame.win_prob;
    this.bar.set(this.withheld ? null : frame.win_prob);
    this.timeline.setCursor(frame.tick);
  }

  /**
   * A live match's timeline so far, sent to a spectator who joins (`web_viewer.hub.TimelineHistory`:
   * {ticks, win_prob, score, marks: [{tick, type, team}], newest}); drawn before the frames that
   * follow.  One that is not well formed is ignored: the live frames still draw the timeline.
   */
  setHistory(history) {
    const ticks = history && Array.isArray(history.ticks) ? history.ticks : [];
    if (!ticks.length || !ticks.every((tick, i) => Number.isInteger(tick) && (i === 0 || tick > ticks[i - 1]))) return;
    const newest = ticks[ticks.length - 1];
    const covered = Number.isInteger(history.newest) && history.newest >= newest ? history.newest : newest;
    const timeline = this.timeline;
    if (!timeline.ticks.length) timeline.setSpan(ticks[0], this.model.maxTicks || covered + 1);
    const marks = (Array.isArray(history.marks) ? history.marks : [])
      .filter((mark) => mark && Number.isInteger(mark.tick) && mark.tick <= covered && this.jumpKinds.has(mark.type))
      .map((mark) => ({ tick: mark.tick, side: markSide(mark) }));
    timeline.mergeHistory(ticks, history.win_prob, history.score, marks, covered);
    this.coveredTick = Math.max(this.coveredTick, covered);
    $('timeline-bar').hidden = this.withheld;
  }

  /** A live frame arrived: the timeline grows by it (unless a history already covered it). */
  liveFrame(frame, events) {
    const timeline = this.timeline;
    if (frame.tick <= this.coveredTick) return;
    if (!timeline.ticks.length) {
      const initial = this.model.header.initial || {};
      const first = initial.state?.tick ?? frame.tick;
      timeline.setSpan(first, this.model.maxTicks || frame.tick + 1);
      if (initial.state && initial.state.tick < frame.tick) {
        timeline.push(initial.state.tick, initial.win_prob, stateScore(initial.state, this.model.header.unit_teams || []));
      }
    }
    timeline.push(frame.tick, frame.win_prob, stateScore(frame.state, this.model.header.unit_teams || []));
    for (const e of events) {
      const tick = e.tick ?? frame.tick; // a conflated frame's skipped events carry their own
      if (this.jumpKinds.has(e.type) && tick > this.coveredTick) timeline.addMark({ tick, side: markSide(e) });
    }
    $('timeline-bar').hidden = this.withheld;
  }

  /**
   * A replay opens: its timeline's room is kept from the first frame on, so that the canvas above
   * does not move (and a click aimed at a unit does not miss) when the summary endpoint answers.
   */
  reserveTimeline() {
    $('timeline-bar').hidden = false;
  }

  /** A replay's summary endpoint answer ({summary, timeline}) and its jump events. */
  setReplay(body, firstTick, lastTick, events) {
    const line = body && body.timeline;
    const drawn = Boolean(line && Array.isArray(line.ticks) && line.ticks.length);
    if (drawn) {
      this.timeline.setSpan(firstTick, lastTick);
      this.timeline.setSeries(line.ticks, line.win_prob, line.score);
      this.setMarks(events);
    }
    $('timeline-bar').hidden = !drawn;
    this.setSummary(body && body.summary);
  }

  setMarks(events) {
    this.timeline.setMarks(events.filter((e) => this.jumpKinds.has(e.type)).map((e) => ({ tick: e.tick, side: markSide(e) })));
  }

  /** The live match's result: its summary, opened at once. */
  setResult(result) {
    if (this.withheld) {
      this.withheld = false;
      this.bar.set(this.lastProb);
      $('timeline-bar').hidden = this.timeline.ticks.length === 0;
    }
    if (this.setSummary(result && result.summary)) this.showSummary(true);
  }

  /** Render a summary; false when there is none to show. */
  setSummary(summary) {
    if (!summary || typeof summary !== 'object') return false;
    this.summary = summary;
    renderTurningPoints($('turning-points'), this.model, summary.turning_points, this.onSeek);
    if (!summary.stats && !Array.isArray(summary.turning_points)) return false;
    renderSummary($('summary-panel'), this.model, summary);
    $('btn-summary').hidden = false;
    return true;
  }

  showSummary(open) {
    if (open && !this.summary) return;
    $('summary-panel').hidden = !open;
    $('btn-summary').classList.toggle('active', open);
  }

  /** A replay's cursor reached its last tick: the summary opens once each time it gets there. */
  atEnd(end) {
    if (end && !this.endShown) this.showSummary(true);
    this.endShown = end;
  }

  /** Once per animation frame. */
  draw() {
    this.timeline.draw();
  }

  /** What the tests read (`window.arenaView.panels`). */
  hookData() {
    const t = this.timeline;
    return {
      winProb: this.bar.p,
      timeline: { first: t.first, last: t.last, points: t.ticks.length, marks: t.marks.length, x0: t.x0, x1: t.x1,
        hasProbability: t.hasProbability, firstPoint: t.ticks.length ? t.ticks[0] : null,
        lastPoint: t.ticks.length ? t.ticks[t.ticks.length - 1] : null, increasing: t.increasing,
        markTicks: t.marks.map((mark) => mark.tick) },
      summaryOpen: this.summaryOpen,
      hasSummary: this.summary !== null,
    };
  }
}
