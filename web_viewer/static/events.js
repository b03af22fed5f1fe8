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

/** The kinds of event the replay's "previous / next event" buttons jump between. */
export const JUMP_KINDS = new Set(['death', 'goal']);

const team = (t) => (t === 0 || t === 1 ? TEAM_NAMES[t] : `team ${t}`);
const side = (t) => ({ text: team(t), team: t === 0 || t === 1 ? t : null });

/**
 * One tick's events as feed lines: [{tick, text, kind, team}], in event order.
 * `events` may mix in the skipped events of frames a slow client never saw (each keeps its tick
 * when it has one).  Shots (RTS) are folded into the deaths they cause, not listed one by one.
 */
export function describeEvents(model, tick, events) {
  const lines = [];
  if (!Array.isArray(events) || events.length === 0) return lines;
  // A line is plain text plus parts: strings, or {text, team} to colour a unit or side.
  const push = (event, ...parts) => lines.push({
    tick: event.tick ?? tick,
    text: parts.map((p) => (typeof p === 'string' ? p : p.text)).join(''),
    parts,
    kind: event.type,
    team: event.team ?? null,
  });
  const u = (id) => U(model, id);
  if (model.game === 'rts') {
    const invalid = [0, 0];
    for (const event of events) {
      switch (event.type) {
        case 'death': {
          const at = event.tick ?? tick;
          const killers = events.filter((e) => e.type === 'shot' && e.target === event.unit && (e.tick ?? tick) === at)
            .map((e) => e.unit);
          const who = u(event.unit);
          if (killers.length === 0) push(event, who, ' died');
          else push(event, unitsPart(model, [...new Set(killers)]), ' killed ', who);
          break;
        }
        case 'game_over':
          push(event, gameOverText(event));
          break;
        case 'invalid_action': {
          const t = event.team ?? model.units[event.unit]?.team;
          if (t === 0 || t === 1) invalid[t] += 1;
          break;
        }
        default:
          describeCommon(event, push);
      }
    }
    invalid.forEach((count, t) => {
      if (count) push({ type: 'invalid_action', team: t }, `${count} invalid action${count > 1 ? 's' : ''} by `, side(t));
    });
    return lines;
  }
  if (model.game === 'soccer') {
    for (const event of events) {
      switch (event.type) {
        case 'pass':
          push(event, 'pass ', u(event.unit), ' → ', u(event.to));
          break;
        case 'interception':
          push(event, u(event.by), ' intercepted a pass from ', u(event.unit));
          break;
        case 'shot': {
          const out = `shot by `;
          const at = ` (${event.distance ?? '?'} out) `;
          if (event.result === 'goal') break; // the goal line says it
          if (event.result === 'blocked') push(event, out, u(event.unit), at, 'blocked by ', u(event.by));
          else {
            const words = { goal: 'scores', miss: 'missed', out_of_range: 'out of range' };
            push(event, out, u(event.unit), at, words[event.result] || String(event.result));
          }
          break;
        }
        case 'tackle':
          push(event, u(event.unit), ' tackles ', u(event.target), event.success ? ' and wins the ball' : ', no luck');
          break;
        case 'steal':
          push(event, u(event.unit), ' steals the ball from ', u(event.from));
          break;
        case 'goal':
          push(event, 'goal by ', u(event.unit), event.how ? ` (${event.how})` : '');
          break;
        case 'kickoff':
          push(event, 'kick-off ', side(event.team));
          break;
        case 'game_over':
          push(event, gameOverText(event));
          break;
        case 'invalid_action':
          push(event, 'invalid action by ', u(event.unit));
          break;
        default:
          describeCommon(event, push);
      }
    }
    return lines;
  }
  for (const event of events) describeCommon(event, push);
  return lines;
}

function describeCommon(event, push) {
  switch (event.type) {
    case 'team_fault':
      push(event, side(event.team), ` fault${event.faults ? ` #${event.faults}` : ''}: ${event.reason || ''}`);
      break;
    case 'team_disabled':
      push(event, side(event.team), ` disabled: ${event.reason || ''}`);
      break;
    case 'forfeit':
      push(event, side(event.team), ` forfeits: ${event.reason || ''}`);
      break;
    case 'shot':
      break;
    default:
      if (event.type) push(event, event.type.replace(/_/g, ' '));
  }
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
