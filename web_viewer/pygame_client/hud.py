"""The HUD around and over the canvas (web_viewer/static/hud.js, view.html, style.css): the top
bar, the side panel (scoreboard, controls, selection, decision times, event feed), the bottom help
line, and the overlays (the result banner, pause, errors, toasts)."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Sequence
from typing import Any

import pygame

from arena.games.kit import FeedLine, score_text, winner_text
from web_viewer.pygame_client.controller import HELP, HELP_LINE, TOAST_S, Controller
from web_viewer.pygame_client.geometry import controlled_player
from web_viewer.pygame_client.hud_model import SummaryView, Table, percent, summary_view, win_probability
from web_viewer.pygame_client.look import (
    ACCENT,
    BAD,
    BAR_BG,
    BORDER,
    CONTROLLED,
    FEED_RULE,
    GOLD,
    GOOD,
    MUTED,
    PANEL_2,
    TEAM_COLORS,
    TEAM_NAMES,
    TEXT,
    WARN,
    Color,
)
from web_viewer.pygame_client.model import Scene
from web_viewer.pygame_client.paint import Text, circle


class Hud:
    """Draws the HUD of a `Scene` and the controller's UI state; caches the feed's rows and the
    controls help."""

    def __init__(self, text: Text) -> None:
        self.text = text
        self._feed_rows: dict[tuple[int, int, str], pygame.Surface] = {}
        self._help_key: Any = None
        self._help_surface: pygame.Surface | None = None
        self.win_prob: float | None = None
        """Team 0's win probability the bar showed last (None: the bar is hidden)."""
        self.win_prob_rect: pygame.Rect | None = None
        """Where the bar was drawn (team 0's colour from the left, team 1's from the right)."""
        self.summary: SummaryView | None = None
        """The end-of-match summary shown last (None: not shown)."""
        self.summary_rect: pygame.Rect | None = None
        self._summary_key: Any = None
        self._summary_surface: pygame.Surface | None = None

    def _pill(self, surf: pygame.Surface, text: str, center: tuple[float, float], color: Sequence[int],
              border: Sequence[int], px: int = 15, radius: int | None = None, pad: tuple[int, int] = (36, 14)) -> pygame.Rect:
        label = self.text.render(text, px, color)
        rect = label.get_rect(center=(round(center[0]), round(center[1]))).inflate(*pad)
        r = rect.h // 2 if radius is None else radius
        pygame.draw.rect(surf, (15, 19, 26), rect, border_radius=r)
        pygame.draw.rect(surf, border, rect, 1, border_radius=r)
        surf.blit(label, label.get_rect(center=rect.center))
        return rect

    def draw_overlays(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller) -> None:
        outcome = scene.state.get("outcome") if scene.state else None
        if outcome is None and scene.result is not None:
            r = scene.result
            outcome = {"winner": r.get("winner"), "score": r.get("score"), "reason": r.get("end_reason")}
        if outcome:  # the banner
            words = [winner_text(outcome.get("winner")), score_text(outcome.get("score"))]
            if outcome.get("reason"):
                words.append("· " + str(outcome["reason"]).replace("_", " "))
            winner = outcome.get("winner")
            color = TEAM_COLORS[winner] if winner in (0, 1) else TEXT
            rect = self._pill(surf, " ".join(w for w in words if w), (canvas.centerx, canvas.y + 30), color,
                              color if winner in (0, 1) else BORDER)
            if scene.result is not None:
                replay = scene.result.get("replay")
                view = summary_view(scene.model, scene.result) if scene.model is not None else None
                note = "match over" + (" · F2: summary" if view is not None else "") + " · Esc to close" \
                    + (f" · replay {os.path.basename(str(replay))}" if replay else "")
                self.text.draw(surf, note, 12, MUTED, (canvas.centerx, rect.bottom + 12), "center")
                self._draw_summary(surf, canvas, rect.bottom + 26, view if ui.summary else None)
            else:
                self.summary = self.summary_rect = None
        else:
            self.summary = self.summary_rect = None
        if scene.paused and not outcome:
            text = "PAUSED · P to resume" if scene.side is not None else "PAUSED by the player"
            self._pill(surf, text, canvas.center, WARN, WARN, 20, radius=8, pad=(52, 20))
        if scene.error:
            self._pill(surf, scene.error[:140], (canvas.centerx, canvas.centery + 60), (255, 208, 203), BAD, 13, radius=6)
        # Toasts, bottom left, newest last.
        now = time.monotonic()
        ui.toasts = [t for t in ui.toasts if now - t.at < TOAST_S]
        y = canvas.bottom - 12
        for toast in reversed(ui.toasts):
            color, border = ((255, 208, 203), BAD) if toast.kind == "error" else ((216, 255, 224), (47, 107, 69))
            label = self.text.render(toast.text[:120], 13, color)
            rect = pygame.Rect(canvas.x + 12, y - label.get_height() - 12, label.get_width() + 24, label.get_height() + 12)
            pygame.draw.rect(surf, (19, 24, 32), rect, border_radius=6)
            pygame.draw.rect(surf, border, rect, 1, border_radius=6)
            surf.blit(label, (rect.x + 12, rect.y + 6))
            y = rect.y - 6

    def draw_top(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene) -> None:
        surf.fill(BAR_BG, rect)
        pygame.draw.line(surf, BORDER, (rect.left, rect.bottom - 1), (rect.right, rect.bottom - 1))
        cy = rect.centery
        x = 16
        pygame.draw.polygon(surf, ACCENT, [(x + 5, cy - 6), (x + 11, cy), (x + 5, cy + 6), (x - 1, cy)])
        x = self.text.draw(surf, "Arena", 16, TEXT, (x + 18, cy), "midleft").right + 12
        playing = scene.side is not None
        if scene.replay:  # style.css .badge.replay
            label = self.text.render("REPLAY", 11, (211, 231, 255))
            box = pygame.Rect(x, cy - 10, label.get_width() + 16, 20)
            pygame.draw.rect(surf, (31, 59, 92), box, border_radius=4)
            surf.blit(label, label.get_rect(midleft=(box.x + 8, cy)))
        else:
            label = self.text.render("PLAYING" if playing else "LIVE", 11, (216, 255, 224) if playing else (255, 217, 216))
            box = pygame.Rect(x, cy - 10, label.get_width() + 30, 20)
            pygame.draw.rect(surf, (31, 92, 51) if playing else (122, 31, 36), box, border_radius=4)
            gx = box.x + 11
            if playing:
                pygame.draw.polygon(surf, CONTROLLED, [(gx - 3, cy - 4), (gx + 4, cy), (gx - 3, cy + 4)])
            else:
                circle(surf, (255, 107, 107), (gx, cy), 3.5)
            surf.blit(label, label.get_rect(midleft=(box.x + 20, cy)))
        x = box.right + 12
        model = scene.model
        if model is not None:
            x = self.text.draw(surf, f"{model.game} · {model.header.get('scenario') or ''}", 15, TEXT, (x, cy), "midleft").right + 14
            if scene.side in (0, 1):
                x = self.text.draw(surf, "you play ", 13, MUTED, (x, cy), "midleft").right
                self.text.draw(surf, TEAM_NAMES[scene.side].upper(), 13, TEAM_COLORS[scene.side], (x, cy), "midleft")
        right = rect.right - 16
        if model is not None and scene.cur is not None:
            tick = f"tick {scene.tick}" + (f" / {model.max_ticks}" if model.max_ticks else "")
            right = self.text.draw(surf, tick, 15, TEXT, (right, cy), "midright").left - 16
        if scene.paused:
            right = self.text.draw(surf, "paused", 13, WARN, (right, cy), "midright").left - 16
        status = scene.status
        if status:
            r = self.text.draw(surf, status, 12, BAD if status == "closed" else MUTED, (right, cy), "midright")
            if status in ("live", "connecting", "reconnecting"):
                circle(surf, GOOD if status == "live" else WARN, (r.left - 8, cy), 3.5)

    def draw_bottom(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene) -> None:
        surf.fill(BAR_BG, rect)
        pygame.draw.line(surf, BORDER, rect.topleft, rect.topright)
        model = scene.model
        text = HELP_LINE["watch"] if scene.side is None or model is None else HELP_LINE.get(str(model.controls), "")
        if scene.side is None and model is not None and model.view == "pitch":
            text = "click: inspect a player · Esc quit"
        self.text.draw(surf, text, 12, MUTED, (14, rect.centery), "midleft")

    def draw_panel(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene, ui: Controller) -> None:
        surf.fill(BAR_BG, rect)
        pygame.draw.line(surf, BORDER, rect.topleft, rect.bottomleft)
        model = scene.model
        if model is None:
            return
        x0, x1 = rect.x + 14, rect.right - 14
        y = rect.y + 12
        state = scene.state
        # Scoreboard.
        alive, total, hp, max_hp = [0, 0], [0, 0], [0, 0], [0, 0]
        if state is not None and model.has_hp:
            for u in model.units:
                total[u.team] += 1
                max_hp[u.team] += u.max_hp
                if state["hp"][u.id] > 0:
                    alive[u.team] += 1
                    hp[u.team] += state["hp"][u.id]
        score = (state or {}).get("score") or [0, 0]
        for t in (0, 1):
            circle(surf, TEAM_COLORS[t], (x0 + 6, y + 10), 6)
            nx = self.text.draw(surf, TEAM_NAMES[t], 15, TEAM_COLORS[t], (x0 + 20, y + 10), "midleft").right + 6
            value = f"{alive[t]} / {total[t]}" if model.has_hp else str(score[t])
            vr = self.text.draw(surf, value, 18, TEXT, (x1, y + 10), "midright")
            spec = self.text.fit(model.teams[t] if t < len(model.teams) else "", 12, vr.left - 8 - nx)
            self.text.draw(surf, spec, 12, MUTED, (nx, y + 11), "midleft")
            if model.has_hp:
                bar = pygame.Rect(x0 + 20, y + 25, x1 - x0 - 20 - 70, 4)
                pygame.draw.rect(surf, (34, 42, 53), bar, border_radius=2)
                if max_hp[t]:
                    pygame.draw.rect(surf, TEAM_COLORS[t], (bar.x, bar.y, round(bar.w * hp[t] / max_hp[t]), bar.h), border_radius=2)
                self.text.draw(surf, f"{hp[t]} hp", 12, MUTED, (x1, y + 27), "midright")
            else:
                self.text.draw(surf, model.team_notes[t], 12, MUTED, (x1, y + 27), "midright")
            y += 46
        y = self._win_prob_bar(surf, x0, x1, y, scene)
        y = self._turning_points(surf, x0, x1, y, scene, (rect.bottom - y) // 3)
        y = self._rule(surf, rect, y)
        if scene.side is not None:
            y = self._play_panel(surf, x0, x1, y, scene, ui)
            y = self._rule(surf, rect, y)
        if model.view == "squads":  # the camera's options
            for label, on, hx in (("fit to units (F)", ui.fit, 0), ("range circles (R)", ui.ranges, 150)):
                box = pygame.Rect(x0 + hx, y, 14, 14)
                if on:
                    pygame.draw.rect(surf, ACCENT, box, border_radius=3)
                    pygame.draw.lines(surf, (255, 255, 255), False, [(box.x + 3, box.y + 7), (box.x + 6, box.y + 10), (box.x + 11, box.y + 4)], 2)
                else:
                    pygame.draw.rect(surf, PANEL_2, box, border_radius=3)
                    pygame.draw.rect(surf, (74, 86, 104), box, 1, border_radius=3)
                self.text.draw(surf, label, 13, TEXT, (box.right + 7, box.centery), "midleft")
            y = self._rule(surf, rect, y + 24)
        y = self._selection(surf, x0, x1, y, scene, ui)
        y = self._rule(surf, rect, y)
        if scene.stats and rect.bottom - y > 200:
            y = self._heading(surf, "DECISION TIME", x0, y)
            cols = (x1 - 130, x1 - 65, x1)
            for label, cx in zip(("mean", "max", "faults"), cols):
                self.text.draw(surf, label, 12, MUTED, (cx, y), "topright")
            y += 18
            for t, row in enumerate(scene.stats[:2]):
                circle(surf, TEAM_COLORS[t], (x0 + 4, y + 7), 4)
                self.text.draw(surf, TEAM_NAMES[t], 12, TEXT, (x0 + 14, y), "topleft")
                for key, cx in zip(("decision_ms_mean", "decision_ms_max"), cols):
                    v = row.get(key) if isinstance(row, dict) else None
                    text = f"{v:.{2 if v < 10 else 1}f} ms" if isinstance(v, (int, float)) else "–"
                    self.text.draw(surf, text, 12, TEXT, (cx, y), "topright")
                faults = row.get("faults") if isinstance(row, dict) else None
                self.text.draw(surf, "–" if faults is None else str(faults), 12, TEXT, (cols[2], y), "topright")
                y += 18
            y = self._rule(surf, rect, y + 4)
        y = self._heading(surf, "EVENTS", x0, y)
        self._feed(surf, pygame.Rect(x0, y, x1 - x0, rect.bottom - y - 6), scene)

    def _play_panel(self, surf: pygame.Surface, x0: int, x1: int, y: int, scene: Scene, ui: Controller) -> int:
        """'You play BLUE', the controls (F1 hides them) and the groups / control line (view.html play-panel)."""
        model, seat = scene.model, scene.side
        assert model is not None and seat is not None, "the play panel is a seat's, in a match"
        key = (model.controls, seat, ui.show_help, x1 - x0)
        if self._help_key != key or self._help_surface is None:
            self._help_key, self._help_surface = key, self._help_block(model.controls, seat, ui.show_help, x1 - x0)
        surf.blit(self._help_surface, (x0, y))
        y += self._help_surface.get_height()
        if model.controls == "orders" and scene.state is not None:
            groups = [(d, [u for u in ids if scene.state["hp"][u] > 0]) for d, ids in sorted(ui.groups.items())]
            groups = [(d, ids) for d, ids in groups if ids]
            status = "groups: " + ", ".join(f"{d} ({len(ids)})" for d, ids in groups) if groups else ""
        elif model.controls == "avatar" and scene.state is not None:
            team = sorted(model.team_units(seat))
            status = ("control: auto (nearest the ball)" if ui.chosen not in team
                      else f"control: player {team.index(ui.chosen) + 1} (E: auto)")
        else:
            status = ""
        if status:
            self.text.draw(surf, status, 12, MUTED, (x0, y))
            y += 18
        return y + 2

    def _help_block(self, controls: str | None, seat: int, show: bool, width: int) -> pygame.Surface:
        """'You play BLUE' and the controls with key caps, drawn once."""
        lines = HELP.get(str(controls), []) if show else []
        wraps = [self._wrap_words(what, 12, width - 96) for _, what in lines]
        height = 26 + 18 + sum(19 + 15 * (len(w) - 1) for w in wraps) + (2 if show else 0)
        block = pygame.Surface((width, height))
        block.fill(BAR_BG)
        x = self.text.draw(block, "You play ", 15, TEXT, (0, 0)).right
        self.text.draw(block, TEAM_NAMES[seat].upper(), 15, TEAM_COLORS[seat], (x, 0))
        self.text.draw(block, "CONTROLS" + ("" if show else "  (F1 shows them)"), 11, MUTED, (0, 26))
        y = 44
        for (keys, _), wrapped in zip(lines, wraps):
            kx = 0
            for part in re.split(r"(\s*/\s*|,\s*)", keys):
                if not part:
                    continue
                if re.fullmatch(r"[\s/,]+", part):
                    kx = self.text.draw(block, part, 11, MUTED, (kx, y + 1)).right
                    continue
                label = self.text.render(part, 10, TEXT)
                cap = pygame.Rect(kx, y, max(18, label.get_width() + 10), 16)
                pygame.draw.rect(block, PANEL_2, cap, border_radius=4)
                pygame.draw.rect(block, (58, 70, 87), cap, 1, border_radius=4)
                pygame.draw.line(block, (58, 70, 87), (cap.x + 2, cap.bottom), (cap.right - 3, cap.bottom))
                block.blit(label, label.get_rect(center=cap.center))
                kx = cap.right + 2
            for k, line in enumerate(wrapped):
                self.text.draw(block, line, 12, TEXT, (96, y + 1 + 15 * k))
            y += 19 + 15 * (len(wrapped) - 1)
        return block.convert() if pygame.display.get_surface() is not None else block

    def _rule(self, surf: pygame.Surface, rect: pygame.Rect, y: int) -> int:
        pygame.draw.line(surf, BORDER, (rect.x + 1, y), (rect.right, y))
        return y + 12

    def _heading(self, surf: pygame.Surface, text: str, x: int, y: int) -> int:
        self.text.draw(surf, text, 11, MUTED, (x, y))
        return y + 22

    def _rows(self, surf: pygame.Surface, rows: list[tuple[str, str]], x0: int, x1: int, y: int) -> int:
        room = x1 - (x0 + 74)
        for k, v in rows:
            self.text.draw(surf, k, 13, MUTED, (x0, y))
            self.text.draw(surf, self.text.fit(v, 13, room), 13, TEXT, (x0 + 74, y))
            y += 19
        return y

    def _selection(self, surf: pygame.Surface, x0: int, x1: int, y: int, scene: Scene, ui: Controller) -> int:
        """SELECTED: the inspected unit (hud.js updateSelection), a squad (updateSquad), or for a
        soccer seat the controlled player."""
        model, state = scene.model, scene.state
        y = self._heading(surf, "SELECTED", x0, y)
        if model is None or state is None:
            return y
        n = len(state["x"])
        living = [u for u in ui.selected if 0 <= u < n and state["hp"][u] > 0] if model.has_hp else []
        uid = ui.inspect if ui.inspect is not None and 0 <= ui.inspect < n else None
        if uid is None and model.controls == "avatar" and scene.side is not None:
            uid = controlled_player(model, state, scene.side, ui.chosen)
        if uid is not None and not (len(living) > 1 and model.units[uid].team == scene.side):
            u = model.units[uid]
            circle(surf, TEAM_COLORS[u.team], (x0 + 5, y + 8), 5)
            title = model.unit_name(uid)
            if model.controls == "avatar" and scene.side == u.team:
                title += "  · you" if uid == controlled_player(model, state, scene.side, ui.chosen) else ""
            self.text.draw(surf, title, 14, TEXT, (x0 + 16, y))
            y += 24
            rows = [("id", str(uid)), ("team", f"{TEAM_NAMES[u.team]} ({model.teams[u.team] or '?'})")]
            if model.has_hp:
                life = state["hp"][uid]
                rows += [("type", u.kind.replace("_", " ")),
                         ("hp", f"{life} / {u.max_hp}" if life > 0 else f"dead (0 / {u.max_hp})"),
                         ("cooldown", str(state["cooldown"][uid])), ("range", f"{u.range:g}")]
            else:
                rows.append(("ball", "has the ball" if state.get("ball_holder") == uid else "–"))
            rows.append(("position", f"({state['x'][uid]}, {state['y'][uid]})"))
            return self._rows(surf, rows, x0, x1, y) + 4
        if len(living) > 1:
            units = [model.units[u] for u in living]
            kinds = sorted({u.kind.replace("_", " ") for u in units})
            circle(surf, TEAM_COLORS[units[0].team], (x0 + 5, y + 8), 5)
            self.text.draw(surf, f"{len(living)} {kinds[0] if len(kinds) == 1 else 'unit'}s selected", 14, TEXT, (x0 + 16, y))
            y += 24
            self.text.draw(surf, "hp", 13, MUTED, (x0, y))
            self.text.draw(surf, f"{sum(state['hp'][u] for u in living)} / {sum(u.max_hp for u in units)}", 13, TEXT, (x0 + 74, y))
            y += 19
            self.text.draw(surf, "ids", 13, MUTED, (x0, y))
            for line in self._wrap_words(", ".join(str(u) for u in living), 13, x1 - x0 - 74):
                self.text.draw(surf, line, 13, TEXT, (x0 + 74, y))
                y += 19
            return y + 4
        hint = "drag a box or click your marines" if scene.side is not None and model.controls == "orders" else "click a unit"
        self.text.draw(surf, hint, 13, MUTED, (x0, y))
        return y + 26

    def _wrap_words(self, text: str, px: int, width: int) -> list[str]:
        out, line = [], ""
        for word in text.split(" "):
            trial = f"{line} {word}" if line else word
            if line and self.text.width(trial, px) > width:
                out.append(line)
                line = word
            else:
                line = trial
        if line:
            out.append(line)
        return out

    def _feed_line(self, line: FeedLine, width: int) -> pygame.Surface:
        """One feed line, wrapped to `width`, as one opaque surface (a blit per line, not per word)."""
        key = (line.tick, width, line.kind + "|" + line.text)
        cached = self._feed_rows.get(key)
        if cached is not None:
            return cached
        if len(self._feed_rows) > 2000:
            self._feed_rows.clear()
        px = 12
        base = GOLD if line.kind == "goal" else WARN if line.kind in ("team_fault", "forfeit", "invalid_action", "team_disabled") else TEXT
        tokens: list[tuple[str, Color]] = [(f"tick {line.tick}", MUTED), (": ", base)]
        for text, team in line.parts:
            color = TEAM_COLORS[team] if team in (0, 1) else base
            tokens += [(w, color) for w in re.split(r"(?<= )", text) if w]
        rows: list[list[tuple[pygame.Surface, int]]] = []
        row: list[tuple[pygame.Surface, int]] = []
        x = 0
        for word, color in tokens:
            word_surf = self.text.render(word, px, color)
            if row and x + word_surf.get_width() > width:
                rows.append(row)
                row, x = [], 0
                if word == " ":
                    continue
            row.append((word_surf, x))
            x += word_surf.get_width()
        if row:
            rows.append(row)
        out = pygame.Surface((max(1, width), 16 * len(rows)))
        out.fill(BAR_BG)
        for k, row in enumerate(rows):
            for word_surf, wx in row:
                out.blit(word_surf, (wx, 16 * k))
        if pygame.display.get_surface() is not None:
            out = out.convert()
        self._feed_rows[key] = out
        return out

    def _feed(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene) -> None:
        y = rect.y
        clip = surf.get_clip()
        surf.set_clip(rect)
        for line in scene.feed:
            if y > rect.bottom:
                break
            indent, bar = 0, None
            if line.kind == "death" and line.team in (0, 1):
                bar, indent = TEAM_COLORS[1 - line.team], 8
            body = self._feed_line(line, rect.w - indent)
            surf.blit(body, (rect.x + indent, y + 3))
            top = y
            y += body.get_height() + 6
            if bar is not None:
                pygame.draw.line(surf, bar, (rect.x, top + 1), (rect.x, y - 3), 2)
            pygame.draw.line(surf, FEED_RULE, (rect.x, y - 1), (rect.right, y - 1))
        surf.set_clip(clip)

    # -- win probability and the end-of-match summary ------------------------------------------
    def _win_prob_bar(self, surf: pygame.Surface, x0: int, x1: int, y: int, scene: Scene) -> int:
        """WIN PROBABILITY: team 0's share of a bar in its colour, team 1's the rest; nothing
        (and no room taken) when the match has no win probability."""
        p = self.win_prob = win_probability(scene)
        if p is None:
            self.win_prob_rect = None
            return y
        self.text.draw(surf, "WIN PROBABILITY", 11, MUTED, (x0, y))
        self.text.draw(surf, f"{TEAM_NAMES[0]} {percent(p)}", 12, TEAM_COLORS[0], (x0, y + 16))
        self.text.draw(surf, f"{percent(1 - p)} {TEAM_NAMES[1]}", 12, TEAM_COLORS[1], (x1, y + 16), "topright")
        bar = self.win_prob_rect = pygame.Rect(x0, y + 34, x1 - x0, 8)
        split = bar.x + round(bar.w * p)
        surf.fill(TEAM_COLORS[1], bar)
        surf.fill(TEAM_COLORS[0], (bar.x, bar.y, split - bar.x, bar.h))
        pygame.draw.line(surf, TEXT, (bar.centerx, bar.y - 2), (bar.centerx, bar.bottom + 1))  # the even mark
        return bar.bottom + 10

    def _turning_points(self, surf: pygame.Surface, x0: int, x1: int, y: int, scene: Scene, room: int) -> int:
        """TURNING POINTS, in tick order, each in the colour of the side it favoured (the browser's
        side panel list); nothing before the match's summary or for a match without a probability."""
        view = summary_view(scene.model, scene.result) if scene.model is not None else None
        if view is None or view.turning_points is None or room < 60:
            return y
        y = self._heading(surf, "TURNING POINTS", x0, y)
        if not view.turning_points:
            self.text.draw(surf, "no large swings", 12, MUTED, (x0, y))
            return y + 22
        bottom = y + room
        for point in view.turning_points:
            for line in self._wrap_words(point.text, 12, x1 - x0):
                if y + 16 > bottom:
                    return y + 4
                self.text.draw(surf, line, 12, TEAM_COLORS[point.side], (x0, y))
                y += 16
            y += 3
        return y + 4

    def _draw_summary(self, surf: pygame.Surface, canvas: pygame.Rect, top: int, view: SummaryView | None) -> None:
        """The summary panel over the canvas, under the result banner (drawn once per result and size)."""
        self.summary = view
        if view is None:
            self.summary_rect = None
            return
        area = pygame.Rect(canvas.x + 24, top, canvas.w - 48, canvas.bottom - 24 - top)
        if area.w < 200 or area.h < 80:
            self.summary_rect = None
            return
        key = (repr(view), area.size)
        if self._summary_key != key or self._summary_surface is None:
            self._summary_key, self._summary_surface = key, self._summary_panel(view, area.w, area.h)
        self.summary_rect = pygame.Rect(area.topleft, self._summary_surface.get_size())
        surf.blit(self._summary_surface, area.topleft)

    ROW_PX = 17
    GAP_PX = 28

    def _summary_panel(self, view: SummaryView, width: int, room: int) -> pygame.Surface:
        """MATCH SUMMARY: the teams' table, beside it (or under it, in a narrow window) the other
        tables; a table longer than the room left ends with how many rows it could not show."""
        blocks = [self._table_surface(t, room - 30) for t in view.tables]
        if view.no_stats:
            blocks.append(self.text.render("this game reports no statistics", 12, MUTED))
        columns: list[list[pygame.Surface]] = [blocks[:1], blocks[1:]]
        side_by_side = len(blocks) > 1 and blocks[0].get_width() + self.GAP_PX + max(b.get_width() for b in blocks[1:]) <= width - 28
        if not side_by_side:
            columns = [blocks]
        heights = [sum(b.get_height() + 10 for b in col) for col in columns]
        panel = pygame.Surface((width, min(room, 30 + max(heights, default=0))))
        panel.fill(BAR_BG)
        pygame.draw.rect(panel, BORDER, panel.get_rect(), 1, border_radius=6)
        self.text.draw(panel, "MATCH SUMMARY", 11, MUTED, (14, 8))
        x = 14
        for col in columns:
            y = 28
            for block in col:
                if y >= panel.get_height() - 8:
                    break
                panel.blit(block, (x, y))
                y += block.get_height() + 10
            x += max((b.get_width() for b in col), default=0) + self.GAP_PX
        return panel

    def _table_surface(self, table: Table, room: int) -> pygame.Surface:
        """One table: its title, the column headings and the rows (team rows with their swatch)."""
        px, row_h = 12, self.ROW_PX
        label_w = max([self.text.width(cells[0], px) for _, cells in table.rows] + [0]) + 16
        widths = [max([self.text.width(table.columns[k], 11)] + [self.text.width(cells[k], px) for _, cells in table.rows]) + 14
                  for k in range(1, len(table.columns))]
        fits = max(1, (room - 2 * row_h) // row_h)
        rows = table.rows if len(table.rows) <= fits else table.rows[:fits - 1]
        height = row_h * (2 + len(rows) + (len(rows) < len(table.rows)))
        block = pygame.Surface((label_w + sum(widths), height))
        block.fill(BAR_BG)
        self.text.draw(block, table.title.upper(), 11, ACCENT, (0, 0))
        x = label_w
        rights = []
        for name, w in zip(table.columns[1:], widths):
            x += w
            rights.append(x)
            self.text.draw(block, name, 11, MUTED, (x, row_h + 1), "topright")
        y = 2 * row_h
        for team, cells in rows:
            label_x = 0
            if team is not None:
                circle(block, TEAM_COLORS[team], (4, y + 8), 4)
                label_x = 12
            self.text.draw(block, cells[0], px, TEXT, (label_x, y))
            for value, right in zip(cells[1:], rights):
                self.text.draw(block, value, px, TEXT, (right, y), "topright")
            y += row_h
        if len(rows) < len(table.rows):
            self.text.draw(block, f"… {len(table.rows) - len(rows)} more (a larger window shows them)", 11, MUTED, (0, y))
        return block
