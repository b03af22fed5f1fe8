// The view's text around the canvas: title, tick, scoreboard, selection, decision times, events.

import { TEAM_COLORS, TEAM_NAMES, el, unitName, winnerText, scoreText } from './common.js';

const $ = (id) => document.getElementById(id);

export class Hud {
  constructor(model, mode) {
    this.model = model;
    this.mode = mode;
    this.lastFeedKey = null;
    this.lastSelectionKey = null;
    this.lastScoreKey = null;
    const badge = $('mode-badge');
    badge.textContent = mode === 'live' ? 'LIVE' : 'REPLAY';
    badge.className = `badge ${mode}`;
    const h = model.header;
    $('match-title').textContent = `${h.game} · ${h.scenario || ''}${h.forked_from ? ' (fork)' : ''}`;
    document.title = `Arena · ${h.game} ${h.scenario || ''} · ${model.teams.join(' vs ')}`;
    this.buildScoreboard();
  }

  buildScoreboard() {
    const board = $('scoreboard');
    board.replaceChildren();
    this.rows = [0, 1].map((t) => {
      const value = el('span', { class: 'team-value' });
      const detail = el('span', { class: 'team-detail muted' });
      const bar = el('span', { class: 'team-bar-fill' });
      bar.style.background = TEAM_COLORS[t];
      const row = el('div', { class: `team-row team-${t}` },
        el('span', { class: 'swatch' }),
        el('span', { class: 'team-name' },
          el('span', { class: 'team-colour' }, TEAM_NAMES[t]),
          el('span', { class: 'team-spec', title: this.model.teams[t] || '' }, this.model.teams[t] || '')),
        value,
        this.model.hasHp ? el('span', { class: 'team-bar' }, bar) : null,
        detail);
      row.querySelector('.swatch').style.background = TEAM_COLORS[t];
      board.append(row);
      return { value, detail, bar };
    });
  }

  setTick(tick, shownTick) {
    const max = this.model.maxTicks;
    $('tick-label').textContent = `tick ${shownTick ?? tick}${max ? ` / ${max}` : ''}`;
  }

  setConnection(text) {
    const node = $('connection');
    node.textContent = text || '';
    node.dataset.state = text || '';
  }

  updateScoreboard(frame) {
    const state = frame.state;
    if (!this.model.hasHp) {
      const score = state.score || [0, 0];
      const key = `${score}`;
      if (key === this.lastScoreKey) return;
      this.lastScoreKey = key;
      this.rows.forEach((row, t) => {
        row.value.textContent = String(score[t]);
        row.detail.textContent = this.model.teamNotes[t] || '';
      });
      return;
    }
    const key = `${state.hp}`;
    if (key === this.lastScoreKey) return;
    this.lastScoreKey = key;
    const alive = [0, 0]; const total = [0, 0]; const hp = [0, 0]; const maxHp = [0, 0];
    this.model.units.forEach((u, i) => {
      total[u.team] += 1;
      maxHp[u.team] += u.maxHp || 0;
      if (state.hp[i] > 0) { alive[u.team] += 1; hp[u.team] += state.hp[i]; }
    });
    this.rows.forEach((row, t) => {
      row.value.textContent = `${alive[t]} / ${total[t]}`;
      row.detail.textContent = `${hp[t]} hp`;
      row.bar.style.width = `${maxHp[t] ? (100 * hp[t]) / maxHp[t] : 0}%`;
    });
  }

  updateSelection(id, frame) {
    const node = $('selection');
    const state = frame && frame.state;
    const key = id === null || id === undefined || !state ? 'none'
      : `${id}|${state.x[id]}|${state.y[id]}|${state.hp?.[id]}|${state.cooldown?.[id]}|${state.ball_holder}|${state.alive?.[id]}`;
    if (key === this.lastSelectionKey) return;
    this.lastSelectionKey = key;
    if (key === 'none') {
      node.className = 'selection muted';
      node.textContent = 'click a unit';
      return;
    }
    const u = this.model.units[id];
    const rows = [['id', String(id)], ['team', `${TEAM_NAMES[u.team]} (${this.model.teams[u.team] || '?'})`]];
    if (this.model.hasHp) {
      const hp = state.hp[id];
      rows.push(['type', u.kind.replace(/_/g, ' ')]);
      rows.push(['hp', hp > 0 ? `${hp} / ${u.maxHp}` : `dead (0 / ${u.maxHp})`]);
      rows.push(['cooldown', String(state.cooldown[id])]);
      rows.push(['range', String(u.range)]);
    } else if (state.ball_holder !== undefined) {
      rows.push(['ball', state.ball_holder === id ? 'has the ball' : '–']);
    } else if (Array.isArray(state.alive)) {
      rows.push(['status', state.alive[id] ? 'in play' : 'out']);
    }
    rows.push(['position', `(${state.x[id]}, ${state.y[id]})`]);
    node.className = 'selection';
    node.replaceChildren(el('div', { class: 'sel-title' },
      el('span', { class: 'swatch', style: `background:${TEAM_COLORS[u.team]}` }), unitName(this.model, id)),
    el('dl', {}, rows.map(([k, v]) => [el('dt', {}, k), el('dd', {}, v)])));
  }

  /** Several selected units (a player's RTS selection): how many, their hp, their ids. */
  updateSquad(ids, frame) {
    const node = $('selection');
    const state = frame && frame.state;
    if (!state) return;
    const key = `squad|${ids}|${ids.map((id) => state.hp[id])}`;
    if (key === this.lastSelectionKey) return;
    this.lastSelectionKey = key;
    const units = ids.map((id) => this.model.units[id]).filter(Boolean);
    const team = units.length ? units[0].team : 0;
    const hp = ids.reduce((a, id) => a + Math.max(0, state.hp[id] || 0), 0);
    const maxHp = units.reduce((a, u) => a + (u.maxHp || 0), 0);
    const kinds = [...new Set(units.map((u) => u.kind.replace(/_/g, ' ')))];
    node.className = 'selection';
    node.replaceChildren(el('div', { class: 'sel-title' },
      el('span', { class: 'swatch', style: `background:${TEAM_COLORS[team]}` }),
      `${ids.length} ${kinds.length === 1 ? kinds[0] : 'unit'}s selected`),
    el('dl', {}, [['hp', `${hp} / ${maxHp}`], ['ids', ids.join(', ')]].map(([k, v]) => [el('dt', {}, k), el('dd', {}, v)])));
  }

  /** Decision times per team: [{decision_ms_mean, decision_ms_max, faults}, ...]. */
  setStats(teams, title, perTick) {
    $('stats-title').textContent = title || 'Decision time';
    const node = $('stats');
    if (!Array.isArray(teams) || teams.length === 0) {
      node.className = 'stats muted';
      node.textContent = '–';
      return;
    }
    const fmt = (v) => (typeof v === 'number' ? `${v.toFixed(v < 10 ? 2 : 1)} ms` : '–');
    node.className = 'stats';
    node.replaceChildren(el('table', {},
      el('thead', {}, el('tr', {}, el('th', {}, ''), el('th', {}, 'mean'), el('th', {}, 'max'),
        perTick ? el('th', {}, 'tick') : null, el('th', {}, 'faults'))),
      el('tbody', {}, teams.slice(0, 2).map((t, i) => el('tr', {},
        el('td', {}, el('span', { class: 'swatch', style: `background:${TEAM_COLORS[i]}` }), TEAM_NAMES[i]),
        el('td', {}, fmt(t && t.decision_ms_mean)),
        el('td', {}, fmt(t && t.decision_ms_max)),
        perTick ? el('td', {}, fmt(perTick[i])) : null,
        el('td', {}, t && t.faults !== undefined ? String(t.faults) : '–'))))));
  }

  /** Feed lines, newest first: [{tick, text, kind, team}]. */
  setFeed(lines, key) {
    if (key !== undefined && key === this.lastFeedKey) return;
    this.lastFeedKey = key;
    const feed = $('feed');
    const part = (p) => (typeof p === 'string' ? p
      : el('span', { class: p.team === 0 || p.team === 1 ? `t${p.team}` : '' }, p.text));
    feed.replaceChildren(...lines.map((line) => el('li', { class: `feed-${line.kind} ${line.team === 0 || line.team === 1 ? `side${line.team}` : ''}` },
      el('span', { class: 'feed-tick' }, `tick ${line.tick}`), ': ', (line.parts || [line.text]).map(part))));
  }

  setBanner(outcome) {
    const banner = $('banner');
    if (!outcome) {
      banner.hidden = true;
      return;
    }
    const who = winnerText(outcome.winner);
    const text = [who, scoreText(outcome.score), outcome.reason ? `· ${String(outcome.reason).replace(/_/g, ' ')}` : '']
      .filter(Boolean).join(' ');
    if (banner.textContent !== text) banner.textContent = text;
    banner.className = `banner ${outcome.winner === 0 ? 't0' : outcome.winner === 1 ? 't1' : ''}`;
    banner.hidden = false;
  }

  setMessage(text, html) {
    const node = $('message');
    if (!text && !html) {
      node.hidden = true;
      return;
    }
    node.hidden = false;
    if (html) node.replaceChildren(html);
    else node.textContent = text;
  }
}
