"""What every family's renderer shares: pygame on demand, the palette, a push's arrow, a batch's tiles, and the
off-screen surface with its window, array copy and pickling (:class:`Canvas`)."""

from __future__ import annotations

import numpy as np
from gymnasium.error import DependencyNotInstalled

_INSTALL_HINT = 'pygame is not installed, run `pip install "segway-gym[render]"` (or `pip install pygame`)'

BACKGROUND = (255, 255, 255)
TRACK = (90, 90, 90)
LIMIT = (200, 60, 60)
WHEEL = (50, 50, 60)
SPOKE = (235, 190, 60)
BODY = (70, 120, 200)
CENTRE = (20, 40, 90)
TORQUE_POSITIVE = (220, 80, 40)
TORQUE_NEGATIVE = (40, 150, 90)
TEXT = (30, 30, 30)
PUSH = (200, 40, 160)
COMMAND = (230, 150, 20)


def import_pygame():
    """pygame and its gfxdraw, or Gymnasium's DependencyNotInstalled with the hint."""
    try:
        import pygame
        from pygame import gfxdraw
    except ImportError as error:
        raise DependencyNotInstalled(_INSTALL_HINT) from error
    return pygame, gfxdraw


def tile(frame, shown: int) -> np.ndarray:
    """The frames ``frame(i)`` of the first ``shown`` envs of a batch on a grid, as square as it goes (white tiles
    fill the last row): what a batch's ``render()`` returns."""
    columns = int(np.ceil(np.sqrt(shown)))
    rows = int(np.ceil(shown / columns))
    tiles = [frame(i) for i in range(shown)]
    tiles += [np.full_like(tiles[0], 255)] * (rows * columns - shown)
    grid = [np.concatenate(tiles[r * columns:(r + 1) * columns], axis=1) for r in range(rows)]
    return np.concatenate(grid, axis=0)


def push_arrow(pygame, surf, head, direction, magnitude: float) -> None:
    """A push on the body at C: an arrow ending at ``head`` (px) that points along the screen's unit
    ``direction``, its length growing with the force's ``magnitude`` (N)."""
    length = 25 + min(75.0, magnitude / 3.0)
    dx, dy = direction
    tail = (head[0] - dx * length, head[1] - dy * length)
    pygame.draw.line(surf, PUSH, tail, head, 4)
    back = (head[0] - 12 * dx, head[1] - 12 * dy)
    pygame.draw.polygon(surf, PUSH, [head, (back[0] + 7 * dy, back[1] - 7 * dx), (back[0] - 7 * dy, back[1] + 7 * dx)])


class Canvas:
    """An off-screen pygame surface that a family's renderer draws on (its ``draw``), copied out as an array
    (``rgb_array``) or shown in a window paced at ``render_fps`` (``human``)."""

    def __init__(self, render_fps: int, width: int, height: int, caption: str = "segway-gym"):
        self.caption = caption  # the window's title: the env id
        self.render_fps = render_fps
        self.width = width
        self.height = height
        self.window = None
        self.clock = None
        self.surface = None
        self.font = None

    def __getstate__(self) -> dict:
        # pygame surfaces, windows and fonts do not pickle; they are made again on the next draw.
        return {**self.__dict__, "window": None, "clock": None, "surface": None, "font": None}

    def to_array(self, surface=None) -> np.ndarray:
        """HxWx3 uint8 copy of the drawn surface."""
        pygame, _ = import_pygame()
        surface = self.surface if surface is None else surface
        return np.transpose(np.array(pygame.surfarray.pixels3d(surface)), axes=(1, 0, 2)).copy()

    def show(self) -> None:
        """Blit the drawn surface to a window, paced at ``render_fps``."""
        pygame, _ = import_pygame()
        if self.window is None:
            pygame.init()
            pygame.display.init()
            pygame.display.set_caption(self.caption)
            self.window = pygame.display.set_mode((self.width, self.height))
            self.clock = pygame.time.Clock()
        pygame.event.pump()
        self.window.blit(self.surface, (0, 0))
        pygame.display.flip()
        self.clock.tick(self.render_fps)

    def close(self) -> None:
        if self.window is not None:
            pygame, _ = import_pygame()
            pygame.display.quit()
            pygame.quit()
            self.window = None
