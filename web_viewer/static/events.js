// Events in words, for the feed, and the events worth jumping to.

import { TEAM_NAMES, unitName, winnerText, scoreText } from './common.js';

/** A unit as a feed part: its name, coloured by its team. */
function U(model, id) {
  return { text: unitName(model, id), team: model.units[id] ? model.units[id].team : null };
}

/** Several units of one side as one part: "marines 3, 5 and 6 (blue)". */
function unitsPart(model, ids) {
  if (ids.length === 1) return U(model, ids[0]);
  const first = model.units[ids[0]];
  if (!first || ids.some((id) => !model.units[id] || model.units[id].team !== first.team || model.units[id].kind !== first.kind)) {
    return { text: ids.map((id) => unitName(model, id)).join(' and '), team: null };
  }
  const list = `${ids.slice(0, -1).join(', ')} and ${ids[ids.length - 1]}`;
  return { text: `${first.kind.replace(/_/g, ' ')}s ${list} (${TEAM_NAMES[first.team]})`, team: first.team };
}

/** The kinds of event the replay's "previous / next event" buttons jump between: the kit's. */
export function jumpKinds(kit) {
  return new Set((kit && kit.jumps) || []);
}

const team = (t) => (t === 0 || t === 1 ? TEAM_NAMES[t] : `team ${t}`);
const side = (t) => ({ text: team(t), team: t === 0 || t === 1 ? t : null });
const present = (v) => v !== undefined && v !== null && v !== '' && !(Array.isArray(v) && v.length === 0);
const FIELD = /\{([@#!]?)([a-z_]+)(?:\|([^}]*))?\}/g;

/** A rule's text with its fields filled in, as parts (see arena/games/kit.py, "Event rules"). */
function render(model, text, event) {
  const parts = [];
  let at = 0;
  for (const match of text.matchAll(FIELD)) {
    if (match.index > at) parts.push(text.slice(at, match.index));
    const [, sigil, name, fallback] = match;
    const value = event[name];
    if (sigil === '@') parts.push(Array.isArray(value) ? unitsPart(model, value) : U(model, value));
    else if (sigil === '#') parts.push(side(value));
    else if (sigil === '!') parts.push(gameOverText(event));
    else parts.push(present(value) ? String(value) : (fallback || ''));
    at = match.index + match[0].length;
  }
  if (at < text.length) parts.push(text.slice(at));
  return parts;
}

/** The text of the first variant of a rule that fits the event (null: the event is not shown). */
function choose(rule, event) {
  for (const variant of rule.variants || []) {
    const when = Object.entries(variant.when || {}).every(([k, v]) => event[k] === v);
    if (when && (variant.has || []).every((k) => present(event[k]))) return variant.text ?? null;
  }
  return null;
}

/**
 * One tick's events as feed lines: [{tick, text, kind, team}], in event order, by the game kit's
 * event rules (the model's `kit.events`, sent by the server; the interpreter is the one of
 * arena/games/kit.py).  `events` may mix in the skipped events of frames a slow client never saw
 * (each keeps its tick when it has one).
 */
export function describeEvents(model, tick, events) {
  const lines = [];
  if (!Array.isArray(events) || events.length === 0) return lines;
  const rules = (model.kit && model.kit.events) || {};
  // A line is plain text plus parts: strings, or {text, team} to colour a unit or side.
  const push = (event, at, parts) => lines.push({
    tick: at,
    text: parts.map((p) => (typeof p === 'string' ? p : p.text)).join(''),
    parts,
    kind: event.type,
    team: event.team ?? null,
  });
  const tallies = new Map();
  for (let event of events) {
    const kind = event.type;
    const rule = rules[kind];
    const at = event.tick ?? tick;
    if (!rule) {
      if (kind) push(event, at, [String(kind).replace(/_/g, ' ')]);
      continue;
    }
    if (rule.tally) {
      const t = event.team ?? model.units[event.unit]?.team;
      if (t === 0 || t === 1) {
        if (!tallies.has(kind)) tallies.set(kind, [0, 0]);
        tallies.get(kind)[t] += 1;
      }
      continue;
    }
    const collect = rule.collect;
    if (collect) {
      const gathered = [];
      for (const other of events) {
        const value = other[collect.value];
        if (other.type === collect.type && other[collect.key] === event.unit && (other.tick ?? tick) === at
            && !gathered.includes(value)) gathered.push(value);
      }
      event = { ...event, [collect.as]: gathered };
    }
    const text = choose(rule, event);
    if (text !== null) push(event, at, render(model, text, event));
  }
  for (const [kind, counts] of tallies) {
    counts.forEach((count, t) => {
      if (!count) return;
      const fields = { type: kind, team: t, count, s: count > 1 ? 's' : '' };
      const text = choose(rules[kind], fields);
      if (text !== null) push(fields, tick, render(model, text, fields));
    });
  }
  return lines;
}

export function gameOverText(event) {
  const parts = ['game over:', winnerText(event.winner)];
  const score = scoreText(event.score);
  if (score) parts.push(score);
  if (event.reason) parts.push(`(${event.reason.replace(/_/g, ' ')})`);
  return parts.filter(Boolean).join(' ');
}

/** All events of a frame: its own, then those of the frames a slow client skipped. */
export function frameEvents(frame) {
  if (!frame) return [];
  const own = frame.events || [];
  const skipped = frame.skipped_events;
  if (!Array.isArray(skipped) || skipped.length === 0) return own;
  return skipped.concat(own);
}
