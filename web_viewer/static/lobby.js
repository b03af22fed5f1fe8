// The lobby: live matches and replays from /ws/lobby, a form that takes a seat in a new match
// (`play`, then the returned /play/<id>?token=... page), and a form that starts a match to watch.

import { el, probability, wsUrl, TEAM_COLORS, TEAM_NAMES, scoreText, winnerText } from './common.js';

const $ = (id) => document.getElementById(id);
const DEFAULT_RATE = { rts: 20, soccer: 10 };
const NAME = /^[A-Za-z0-9_-]{1,32}$/;

let socket = null;
let retryMs = 500;
let games = {};
let gamesKey = '';
let pendingStart = false;
let pendingPlay = false;
let rateEdited = false;
let playRateEdited = false;

window.arenaLobby = { connected: false, matches: [], replays: [], updates: 0 };

function connect() {
  setStatus('connecting', 'connecting…');
  const ws = new WebSocket(wsUrl('/ws/lobby'));
  socket = ws;
  ws.addEventListener('open', () => {
    retryMs = 500;
    window.arenaLobby.connected = true;
    setStatus('live', 'connected');
  });
  ws.addEventListener('message', (event) => {
    let message;
    try {
      message = JSON.parse(event.data);
    } catch (_) {
      return;
    }
    receive(message);
  });
  ws.addEventListener('close', () => {
    if (socket !== ws) return;
    window.arenaLobby.connected = false;
    if (pendingStart) startFailed('the connection dropped before the match started; try again');
    if (pendingPlay) playFailed('the connection dropped before the match started; try again');
    setStatus('reconnecting', `disconnected — retrying in ${(retryMs / 1000).toFixed(1)} s`);
    setTimeout(connect, retryMs);
    retryMs = Math.min(retryMs * 2, 8000);
  });
}

function setStatus(state, text) {
  const node = $('lobby-status');
  node.dataset.state = state;
  node.textContent = text;
}

function receive(message) {
  switch (message.type) {
    case 'lobby':
      window.arenaLobby.updates += 1;
      renderMatches(message.matches || []);
      renderReplays(message.replays || []);
      renderTournaments(message.tournaments || []);
      if (message.games) setGames(message.games);
      break;
    case 'match_started':
      pendingStart = false;
      if (message.watch) location.href = message.watch;
      break;
    case 'seat':
      pendingPlay = false;
      if (message.play) location.href = message.play;
      break;
    case 'error':
      // Answers come in order; only one form waits at a time.
      if (pendingPlay) playFailed(message.message || 'the server refused the match');
      else if (pendingStart) startFailed(message.message || 'the server refused the match');
      else console.warn('lobby:', message.message);
      break;
    default:
      break;
  }
}

// -- live matches ------------------------------------------------------------------------------
function teamsCell(teams) {
  return el('td', { class: 'teams' },
    el('span', { class: 'team-tag t0' }, (teams && teams[0]) || '?'),
    el('span', { class: 'vs' }, ' vs '),
    el('span', { class: 'team-tag t1' }, (teams && teams[1]) || '?'));
}

/** Team 0's win probability now (a small bar and the leader's share), "close" while it is near
 * even; empty when the match has no probability (a custom scenario). */
function winProbCell(m) {
  const p = probability(m.win_prob);
  if (p === null) return el('td', { class: 'winprob muted' }, '–');
  const fill = el('span');
  fill.style.width = `${100 * p}%`;
  fill.style.background = TEAM_COLORS[0];
  const bar = el('span', { class: 'mini-wp' }, fill);
  bar.style.background = TEAM_COLORS[1];
  const leader = p >= 0.5 ? 0 : 1;
  const share = Math.round(100 * (leader === 0 ? p : 1 - p));
  return el('td', { class: 'winprob', dataset: { p: String(p) }, title: `${TEAM_NAMES[0]} wins with probability ${p}` },
    bar, el('span', { class: `t${leader}` }, `${TEAM_NAMES[leader]} ${share}%`),
    m.close ? el('span', { class: 'close-tag', title: 'the win probability is near even' }, 'close') : null);
}

function renderMatches(matches) {
  window.arenaLobby.matches = matches;
  const body = $('matches');
  const sorted = [...matches].sort((a, b) => (a.status === b.status ? 0 : a.status === 'running' ? -1 : 1));
  body.replaceChildren(...sorted.map((m) => {
    const watch = m.watch || `/watch/${encodeURIComponent(m.id)}`;
    const label = games[m.game]?.score_label; // the game kit's word for its score ("alive")
    const score = label && scoreText(m.score) ? `${scoreText(m.score)} ${label}` : scoreText(m.score);
    const status = m.status === 'finished' ? (winnerText(m.winner) || 'finished') : 'running';
    const tick = m.max_ticks ? `${m.tick} / ${m.max_ticks}` : String(m.tick ?? '');
    return el('tr', { class: `match-row ${m.status || ''}${m.close ? ' close' : ''}`, dataset: { id: m.id } },
      el('td', {}, el('a', { href: watch, class: 'watch-link' }, m.game || '?')),
      el('td', {}, m.scenario || ''),
      teamsCell(m.teams),
      el('td', { class: 'num' }, tick),
      el('td', { class: 'num' }, score),
      winProbCell(m),
      el('td', {}, el('span', { class: `status ${m.status || ''}` }, status)),
      el('td', {}, el('a', { href: watch, class: 'button small' }, m.status === 'finished' ? 'view' : 'watch')));
  }));
  $('matches-empty').hidden = matches.length > 0;
  $('matches-table').hidden = matches.length === 0;
}

// -- replays -----------------------------------------------------------------------------------
function when(mtime) {
  const date = typeof mtime === 'number' ? new Date(mtime * 1000) : new Date(mtime);
  if (Number.isNaN(date.getTime())) return '';
  const today = new Date();
  const sameDay = date.toDateString() === today.toDateString();
  return sameDay ? date.toLocaleTimeString() : date.toLocaleString();
}

function size(bytes) {
  if (typeof bytes !== 'number') return '';
  if (bytes < 1024) return `${bytes} B`;
  if (bytes < 1024 * 1024) return `${(bytes / 1024).toFixed(0)} KiB`;
  return `${(bytes / 1024 / 1024).toFixed(1)} MiB`;
}

function mtimeValue(r) {
  return typeof r.mtime === 'number' ? r.mtime : Date.parse(r.mtime) / 1000 || 0;
}

function renderReplays(replays) {
  window.arenaLobby.replays = replays;
  const body = $('replays');
  const sorted = [...replays].sort((a, b) => mtimeValue(b) - mtimeValue(a));
  body.replaceChildren(...sorted.map((r) => {
    const href = `/replay/${encodeURIComponent(r.file)}`;
    const result = r.error ? el('span', { class: 'error' }, 'unreadable')
      : el('span', { class: r.winner === 0 ? 't0' : r.winner === 1 ? 't1' : '' },
        [winnerText(r.winner), scoreText(r.score)].filter(Boolean).join(' '));
    return el('tr', { class: 'replay-row', dataset: { file: r.file } },
      el('td', {}, el('a', { href, class: 'replay-link', title: r.file }, when(r.mtime) || r.file)),
      el('td', {}, r.game || ''),
      el('td', {}, r.scenario || ''),
      teamsCell(r.teams),
      el('td', {}, result),
      el('td', { class: 'num' }, r.ticks ?? ''),
      el('td', { class: 'num muted' }, size(r.size)));
  }));
  $('replays-empty').hidden = replays.length > 0;
  $('replays-table').hidden = replays.length === 0;
}

// -- tournaments -------------------------------------------------------------------------------
function renderTournaments(tournaments) {
  window.arenaLobby.tournaments = tournaments;
  $('tournaments').replaceChildren(...tournaments.map((t) => {
    const leaders = (t.standings || []).slice(0, 3)
      .map((s) => `${s.team} ${Number(s.rating).toFixed(1)} ± ${Number(s.uncertainty).toFixed(1)} (${s.wins}-${s.draws}-${s.losses})`);
    return el('tr', { class: 'tournament-row', dataset: { name: t.name } },
      el('td', { title: t.path || '' }, t.name),
      el('td', { class: t.status === 'running' ? 'live' : t.status === 'error' ? 'error' : '' }, t.error ? `error: ${t.error}` : t.status),
      el('td', {}, [t.game, t.scenario].filter(Boolean).join(' ')),
      el('td', { class: 'num' }, `${t.matches_played ?? 0} / ${t.matches_planned ?? '?'}`),
      el('td', {}, leaders.join(' · ')));
  }));
  $('tournaments-empty').hidden = tournaments.length > 0;
  $('tournaments-table').hidden = tournaments.length === 0;
}

// -- the start form ----------------------------------------------------------------------------
const names = (list) => (list || []).map((x) => (typeof x === 'string' ? x : x.name)).filter(Boolean);

function fill(select, values, preferred) {
  const keep = select.value;
  select.replaceChildren(...values.map((v) => el('option', { value: v }, v)));
  const pick = [keep, ...(preferred || [])].find((v) => values.includes(v));
  if (pick) select.value = pick;
}

function setGames(map) {
  const key = JSON.stringify(map);
  if (key === gamesKey) return;
  gamesKey = key;
  games = map;
  fill($('f-game'), Object.keys(games), ['rts']);
  gameChanged();
  fill($('p-game'), Object.keys(games), ['rts']);
  playGameChanged();
}

// -- the play form -----------------------------------------------------------------------------
function playGameChanged() {
  const game = $('p-game').value;
  const entry = games[game] || {};
  // Every entry is a team spec string: built-ins, and trained agents like "cgrl:rts_10v10".
  const teams = names(entry.teams);
  fill($('p-scenario'), names(entry.scenarios));
  fill($('p-opponent'), teams, ['scripted', teams[0]]);
  fill($('p-assist'), teams, ['scripted', teams[0]]);
  // An assist team runs the players a person does not steer (the game kit's "avatar" controls).
  $('p-assist-wrap').hidden = entry.controls !== 'avatar';
  if (!playRateEdited && entry.ticks_per_second) $('p-tps').value = String(entry.ticks_per_second);
}

function playFailed(text) {
  pendingPlay = false;
  $('p-submit').disabled = false;
  const node = $('play-error');
  node.textContent = text;
  node.hidden = false;
}

function submitPlay(event) {
  event.preventDefault();
  $('play-error').hidden = true;
  const rate = Number($('p-tps').value);
  const name = $('p-name').value.trim() || 'human';
  if (!(rate > 0)) {
    playFailed('ticks per second must be a positive number');
    return;
  }
  if (!NAME.test(name)) {
    playFailed('a player name is 1 to 32 letters, digits, "-" or "_"');
    return;
  }
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    playFailed('not connected to the server yet');
    return;
  }
  if (pendingStart) return;
  try { localStorage.setItem('arena.name', name); } catch (_) { /* private mode */ }
  pendingPlay = true;
  $('p-submit').disabled = true;
  const game = $('p-game').value;
  const message = {
    type: 'play',
    game,
    scenario: $('p-scenario').value || null,
    opponent: $('p-opponent').value,
    side: Number($('p-side').value) === 1 ? 1 : 0,
    ticks_per_second: rate,
    name,
  };
  if (games[game]?.controls === 'avatar' && $('p-assist').value) message.assist = $('p-assist').value;
  socket.send(JSON.stringify(message));
  setTimeout(() => { if (pendingPlay) playFailed('no answer from the server'); }, 10000);
}

function gameChanged() {
  const game = $('f-game').value;
  const entry = games[game] || {};
  const teams = names(entry.teams);
  fill($('f-scenario'), names(entry.scenarios));
  fill($('f-team0'), teams, ['scripted', teams[0]]);
  fill($('f-team1'), teams, ['aggressive', teams[1], teams[0]]);
  if (!rateEdited && DEFAULT_RATE[game]) $('f-tps').value = String(DEFAULT_RATE[game]);
}

function startFailed(text) {
  pendingStart = false;
  $('f-submit').disabled = false;
  const node = $('start-error');
  node.textContent = text;
  node.hidden = false;
}

function submit(event) {
  event.preventDefault();
  const error = $('start-error');
  error.hidden = true;
  const rate = Number($('f-tps').value);
  if (!(rate > 0)) {
    startFailed('ticks per second must be a positive number');
    return;
  }
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    startFailed('not connected to the server yet');
    return;
  }
  if (pendingPlay) return;
  pendingStart = true;
  $('f-submit').disabled = true;
  socket.send(JSON.stringify({
    type: 'start_match',
    game: $('f-game').value,
    scenario: $('f-scenario').value || null,
    teams: [$('f-team0').value, $('f-team1').value],
    ticks_per_second: rate,
  }));
  setTimeout(() => { if (pendingStart) startFailed('no answer from the server'); }, 10000);
}

$('f-game').addEventListener('change', gameChanged);
$('f-tps').addEventListener('input', () => { rateEdited = true; });
$('start-form').addEventListener('submit', submit);
$('p-game').addEventListener('change', playGameChanged);
$('p-tps').addEventListener('input', () => { playRateEdited = true; });
$('play-form').addEventListener('submit', submitPlay);
try {
  const saved = localStorage.getItem('arena.name');
  if (saved && NAME.test(saved)) $('p-name').value = saved;
} catch (_) { /* private mode */ }
document.querySelectorAll('.swatch.t0').forEach((n) => { n.style.background = TEAM_COLORS[0]; });
document.querySelectorAll('.swatch.t1').forEach((n) => { n.style.background = TEAM_COLORS[1]; });
$('matches-table').hidden = true;
$('replays-table').hidden = true;
$('tournaments-table').hidden = true;
connect();
