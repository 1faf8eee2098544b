"""pygame drawing of the Segway: track, wheel with a spoke, body and torque.

pygame is imported only when a frame is first drawn, so the environment works
(and trains) without it.
"""

from __future__ import annotations

import math

from segway_gym.envs.core.drawing import (
    BACKGROUND,
    BODY,
    CENTRE,
    COMMAND,
    LIMIT,
    SPOKE,
    TEXT,
    TORQUE_NEGATIVE,
    TORQUE_POSITIVE,
    TRACK,
    WHEEL,
    Canvas,
    import_pygame,
    push_arrow,
)
from segway_gym.sim.params import SegwayParams

VIEW_HALF_WIDTH = 3.0
"""m: the most of the track a frame shows either side; on a longer track the view follows the Segway."""


class SegwayRenderer(Canvas):
    """Draws planar states onto an off-screen surface; shows it in a window in human mode."""

    def __init__(self, params: SegwayParams, track_limit: float, render_fps: int,
                 width: int = 600, height: int = 400, caption: str = "segway-gym"):
        super().__init__(render_fps, width, height, caption)
        self.params = params
        self.track_limit = track_limit
        self.view_half_width = min(track_limit, VIEW_HALF_WIDTH)
        self.origin = 0.0  # m: the track position at the centre of the frame
        # Fit the view with a margin and the whole body above the ground.
        self.scale = min(width / (2.4 * self.view_half_width),
                         0.75 * height / (2 * params.wheel_radius + params.body_length))
        self.ground_y = height - 50

    def _to_screen(self, x: float, y: float) -> tuple[int, int]:
        return int(round(self.width / 2 + (x - self.origin) * self.scale)), int(round(self.ground_y - y * self.scale))

    def draw(self, state, torque: float, time_s: float | None = None, push_force: float = 0.0,
             command: float | None = None, command_kind: str | None = None):
        """Draw one frame of ``state`` under ``torque`` (N·m) and a push (N); returns the pygame surface.

        A tracking task's ``command`` is drawn as a flag at the target (``command_kind="position"``) or as
        a speed gauge beside the torque's (``"velocity"``)."""
        pygame, gfxdraw = import_pygame()
        if self.surface is None:
            pygame.font.init()
            self.surface = pygame.Surface((self.width, self.height))
            self.font = pygame.font.Font(None, 22)
        surf = self.surface
        surf.fill(BACKGROUND)
        x, phi, x_dot, _ = (float(v) for v in state)
        p = self.params
        # On a track longer than the view, the view follows the Segway (the metre ticks show it moving).
        self.origin = x if self.track_limit > self.view_half_width and math.isfinite(x) else 0.0

        # Track, its limits where they are in view, and a tick every metre.
        left, ground = self._to_screen(self.origin - 1.2 * self.view_half_width, 0.0)
        right, _ = self._to_screen(self.origin + 1.2 * self.view_half_width, 0.0)
        pygame.draw.line(surf, TRACK, (left, ground), (right, ground), 3)
        for side in (-1, 1):
            if abs(side * self.track_limit - self.origin) <= 1.2 * self.view_half_width:
                sx, _ = self._to_screen(side * self.track_limit, 0.0)
                pygame.draw.line(surf, LIMIT, (sx, ground), (sx, ground - 25), 3)
        first = math.ceil(self.origin - 1.2 * self.view_half_width)
        for metre in range(first, first + int(2.4 * self.view_half_width) + 1):
            mx, _ = self._to_screen(metre, 0.0)
            pygame.draw.line(surf, TRACK, (mx, ground), (mx, ground + 6), 1)
        if command_kind == "position" and command is not None:
            # The target: a flag on a pole.
            fx, _ = self._to_screen(command, 0.0)
            pygame.draw.line(surf, COMMAND, (fx, ground), (fx, ground - 70), 3)
            pygame.draw.polygon(surf, COMMAND, [(fx, ground - 70), (fx + 22, ground - 62), (fx, ground - 54)])

        # Body: a bar from the axle B, tilted by phi (positive leans towards +x).
        axle = (x, p.wheel_radius)
        half_width = 0.06
        direction = (math.sin(phi), math.cos(phi))
        normal = (direction[1], -direction[0])
        tip = (axle[0] + p.body_length * direction[0], axle[1] + p.body_length * direction[1])
        corners = [
            self._to_screen(axle[0] + half_width * normal[0], axle[1] + half_width * normal[1]),
            self._to_screen(tip[0] + half_width * normal[0], tip[1] + half_width * normal[1]),
            self._to_screen(tip[0] - half_width * normal[0], tip[1] - half_width * normal[1]),
            self._to_screen(axle[0] - half_width * normal[0], axle[1] - half_width * normal[1]),
        ]
        gfxdraw.aapolygon(surf, corners, BODY)
        gfxdraw.filled_polygon(surf, corners, BODY)
        centre = self._to_screen(axle[0] + 0.5 * p.body_length * direction[0],
                                 axle[1] + 0.5 * p.body_length * direction[1])
        gfxdraw.filled_circle(surf, *centre, 5, CENTRE)
        if push_force:
            push_arrow(pygame, surf, centre, (1.0 if push_force > 0 else -1.0, 0.0), abs(push_force))

        # Wheel, with a spoke at psi = x / R so that rolling is visible (clockwise for +x).
        wx, wy = self._to_screen(*axle)
        radius_px = max(3, int(round(p.wheel_radius * self.scale)))
        gfxdraw.aacircle(surf, wx, wy, radius_px, WHEEL)
        gfxdraw.filled_circle(surf, wx, wy, radius_px, WHEEL)
        psi = x / p.wheel_radius
        spoke_end = self._to_screen(axle[0] + 0.9 * p.wheel_radius * math.sin(psi),
                                    axle[1] + 0.9 * p.wheel_radius * math.cos(psi))
        pygame.draw.line(surf, SPOKE, (wx, wy), spoke_end, 3)
        gfxdraw.filled_circle(surf, wx, wy, 3, SPOKE)

        # Torque on the wheel: an arc around the axle, its sweep proportional to |u|.
        fraction = max(-1.0, min(1.0, torque / p.max_torque))
        if abs(fraction) > 1e-3:
            colour = TORQUE_POSITIVE if fraction > 0 else TORQUE_NEGATIVE
            arc_radius = radius_px + 8
            rect = pygame.Rect(wx - arc_radius, wy - arc_radius, 2 * arc_radius, 2 * arc_radius)
            sweep = abs(fraction) * 1.5 * math.pi
            # Positive torque drives the wheel clockwise (towards +x): sweep clockwise from the top.
            top = math.pi / 2
            start, stop = (top - sweep, top) if fraction > 0 else (top, top + sweep)
            pygame.draw.arc(surf, colour, rect, start, stop, 4)
            end_angle = start if fraction > 0 else stop
            head = (wx + arc_radius * math.cos(end_angle), wy - arc_radius * math.sin(end_angle))
            pygame.draw.circle(surf, colour, (int(head[0]), int(head[1])), 5)

        # Torque gauge and read-out.
        gauge_left, gauge_top, gauge_width = 20, 20, 200
        pygame.draw.rect(surf, TRACK, (gauge_left, gauge_top, gauge_width, 12), 1)
        mid = gauge_left + gauge_width // 2
        bar = int(round(fraction * gauge_width / 2))
        if bar:
            colour = TORQUE_POSITIVE if bar > 0 else TORQUE_NEGATIVE
            pygame.draw.rect(surf, colour, (min(mid, mid + bar), gauge_top + 1, abs(bar), 10))
        pygame.draw.line(surf, TEXT, (mid, gauge_top - 3), (mid, gauge_top + 14), 1)
        label = f"u = {torque:+7.1f} N·m   phi = {math.degrees(phi):+6.1f}°   x = {x:+5.2f} m"
        if time_s is not None:
            label += f"   t = {time_s:5.2f} s"
        if push_force:
            label += f"   push {push_force:+.0f} N"
        surf.blit(self.font.render(label, True, TEXT), (gauge_left, gauge_top + 20))
        if command_kind == "velocity" and command is not None:
            # Speed gauge: the wheel speed as a bar, the commanded speed as a marker, both on ±2 m/s.
            top, full_scale = gauge_top + 45, 2.0
            pygame.draw.rect(surf, TRACK, (gauge_left, top, gauge_width, 12), 1)
            speed_bar = int(round(max(-1.0, min(1.0, x_dot / full_scale)) * gauge_width / 2))
            if speed_bar:
                pygame.draw.rect(surf, BODY, (min(mid, mid + speed_bar), top + 1, abs(speed_bar), 10))
            marker = mid + int(round(max(-1.0, min(1.0, command / full_scale)) * gauge_width / 2))
            pygame.draw.line(surf, COMMAND, (marker, top - 4), (marker, top + 16), 4)
            pygame.draw.line(surf, TEXT, (mid, top - 3), (mid, top + 14), 1)
            text = f"v = {x_dot:+5.2f} m/s   v_cmd = {command:+5.2f} m/s"
            surf.blit(self.font.render(text, True, TEXT), (gauge_left, top + 20))
        elif command_kind == "position" and command is not None:
            text = f"target x = {command:+5.2f} m   distance {command - x:+5.2f} m"
            surf.blit(self.font.render(text, True, TEXT), (gauge_left, gauge_top + 45))
        return surf
