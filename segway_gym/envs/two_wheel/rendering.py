"""pygame drawing of the two-wheeled Segway: the floor from above (path, trail, machine), its pitch from the side.

pygame is imported only when a frame is first drawn, as for the planar envs' renderer, whose colours and
window handling this one shares.
"""

from __future__ import annotations

import math

import numpy as np

from segway_gym.envs.core.drawing import (
    BACKGROUND,
    BODY,
    CENTRE,
    COMMAND,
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
from segway_gym.sim.two_wheel import TwoWheelParams

GRID = (225, 225, 225)
PATH = (230, 150, 20)
TRAIL = (70, 120, 200)

FLOOR_VIEW = 8.0
"""m of floor across the top view, which follows the machine."""


class TwoWheelRenderer(Canvas):
    """Draws a two-wheeled state: the floor from above on the left, the pitch from the side on the right.

    The surface, window and array handling are the shared :class:`~segway_gym.envs.core.drawing.Canvas`'s; only
    the drawing is its own."""

    def __init__(self, params: TwoWheelParams, render_fps: int, width: int = 800, height: int = 400,
                 caption: str = "segway-gym"):
        super().__init__(render_fps, width, height, caption)
        self.machine = params
        self.floor_scale = min(height, width / 2) / FLOOR_VIEW  # px per m, top view
        side_width = width - height if width > height else width / 2
        self.side_scale = min(side_width / 2.5, 0.6 * height / (2 * params.wheel_radius + 2 * params.body_height))

    def draw(self, state, torques, time_s: float | None = None, trail=(), path: np.ndarray | None = None,
             commands=None, push=(0.0, 0.0)):
        """One frame of ``state`` (the 7-state) under the wheel ``torques`` (N·m): the ``trail`` of floor
        positions, the ``path`` (points, ≥ 2 columns x, y) if any, the riding ``commands`` (v, ψ̇) if any, the
        ``push`` on the body (N, floor axes) as an arrow over it."""
        pygame, gfxdraw = import_pygame()
        if self.surface is None:
            pygame.font.init()
            self.surface = pygame.Surface((self.width, self.height))
            self.font = pygame.font.Font(None, 20 if self.width >= 600 else 14)
        surf = self.surface
        surf.fill(BACKGROUND)
        x, y, heading, pitch, speed, yaw_rate, _ = (float(v) for v in state)
        if not all(map(math.isfinite, (x, y, heading, pitch))):
            x = y = heading = pitch = 0.0
        p = self.machine
        top = min(self.height, self.width // 2)
        scale = self.floor_scale
        centre = (top / 2, self.height / 2)

        def floor(px, py):
            return centre[0] + (px - x) * scale, centre[1] - (py - y) * scale

        # The floor: a grid line every metre, the path, the trail; drawn inside the top view only.
        surf.set_clip(pygame.Rect(0, 0, top, self.height))
        half = FLOOR_VIEW / 2
        for metre in range(math.floor(x - half), math.ceil(x + half) + 1):
            sx = floor(metre, y)[0]
            pygame.draw.line(surf, GRID, (sx, 0), (sx, self.height), 1)
        for metre in range(math.floor(y - half), math.ceil(y + half) + 1):
            sy = floor(x, metre)[1]
            pygame.draw.line(surf, GRID, (0, sy), (top, sy), 1)
        if path is not None:
            near = (np.abs(path[:, 0] - x) < 1.5 * half) & (np.abs(path[:, 1] - y) < 1.5 * half)
            shown = path[near]
            if len(shown) >= 2:
                pygame.draw.lines(surf, PATH, False, [floor(px, py) for px, py in shown[:, :2].tolist()], 3)
        trail = list(trail)[-600:]
        if len(trail) >= 2:
            pygame.draw.lines(surf, TRAIL, False, [floor(px, py) for px, py in trail], 2)

        # The machine from above: the axle, the two wheels, the body's centre of gravity over the floor.
        forward = (math.cos(heading), math.sin(heading))
        left = (-forward[1], forward[0])
        half_track = 0.5 * p.track_width
        for side in (-1, 1):
            hub = (x + side * half_track * left[0], y + side * half_track * left[1])
            corners = [floor(hub[0] + f * p.wheel_radius * forward[0] + w * 0.05 * left[0],
                             hub[1] + f * p.wheel_radius * forward[1] + w * 0.05 * left[1])
                       for f, w in ((1, 1), (1, -1), (-1, -1), (-1, 1))]
            gfxdraw.filled_polygon(surf, corners, WHEEL)
        pygame.draw.line(surf, WHEEL, floor(x - half_track * left[0], y - half_track * left[1]),
                         floor(x + half_track * left[0], y + half_track * left[1]), 3)
        lean = p.body_height * math.sin(pitch)
        body = floor(x + lean * forward[0], y + lean * forward[1])
        gfxdraw.filled_circle(surf, int(body[0]), int(body[1]), max(3, int(0.12 * scale)), BODY)
        force = math.hypot(float(push[0]), float(push[1]))
        if force > 0:  # the screen's y grows downwards
            push_arrow(pygame, surf, body, (float(push[0]) / force, -float(push[1]) / force), force)
        nose = floor(x + 0.5 * forward[0], y + 0.5 * forward[1])
        pygame.draw.line(surf, CENTRE, floor(x, y), nose, 2)
        surf.set_clip(None)
        pygame.draw.line(surf, TRACK, (top, 0), (top, self.height), 1)

        # The pitch from the side: the wheels' axle, the body bar from it.
        side_left = top
        ground = self.height - 40
        axle = (side_left + (self.width - side_left) / 2, ground - p.wheel_radius * self.side_scale)
        pygame.draw.line(surf, TRACK, (side_left + 10, ground), (self.width - 10, ground), 3)
        tip = (axle[0] + 2 * p.body_height * math.sin(pitch) * self.side_scale,
               axle[1] - 2 * p.body_height * math.cos(pitch) * self.side_scale)
        pygame.draw.line(surf, BODY, axle, tip, max(3, int(0.12 * self.side_scale)))
        gfxdraw.filled_circle(surf, int((axle[0] + tip[0]) / 2), int((axle[1] + tip[1]) / 2), 5, CENTRE)
        radius = max(3, int(p.wheel_radius * self.side_scale))
        gfxdraw.filled_circle(surf, int(axle[0]), int(axle[1]), radius, WHEEL)
        gfxdraw.filled_circle(surf, int(axle[0]), int(axle[1]), 3, SPOKE)

        # Read-outs: the two torques as bars, the speeds, the commands.
        gauge_left, gauge_width = side_left + 15, (self.width - side_left) // 2 - 20
        for row, (name, torque) in enumerate(zip(("L", "R"), torques, strict=True)):
            top_y = 12 + 18 * row
            fraction = max(-1.0, min(1.0, float(torque) / p.max_torque))
            mid = gauge_left + 15 + gauge_width // 2
            pygame.draw.rect(surf, TRACK, (gauge_left + 15, top_y, gauge_width, 10), 1)
            bar = int(round(fraction * gauge_width / 2))
            if bar:
                colour = TORQUE_POSITIVE if bar > 0 else TORQUE_NEGATIVE
                pygame.draw.rect(surf, colour, (min(mid, mid + bar), top_y + 1, abs(bar), 8))
            surf.blit(self.font.render(name, True, TEXT), (gauge_left, top_y - 2))
        lines = [f"v = {speed:+5.2f} m/s   yaw rate = {yaw_rate:+5.2f} rad/s",
                 f"pitch = {math.degrees(pitch):+6.1f} deg" + (f"   t = {time_s:5.2f} s" if time_s is not None else "")]
        if commands is not None:
            lines.append(f"command: v = {float(commands[0]):+5.2f} m/s   yaw rate = {float(commands[1]):+5.2f} rad/s")
        for row, text in enumerate(lines):
            surf.blit(self.font.render(text, True, COMMAND if row == 2 else TEXT), (gauge_left, 52 + 18 * row))
        return surf
