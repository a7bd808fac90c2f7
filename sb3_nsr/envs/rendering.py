"""The ``"human"`` render mode of every task: its ``"rgb_array"`` frame shown in a pygame window."""

from __future__ import annotations

import numpy as np


class HumanWindow:
    """
    A pygame window, opened on the first frame, that shows ``rgb_array`` frames scaled up by a whole factor (so
    that grid cells stay sharp) at most ``fps`` frames a second, as PettingZoo's own envs do.

    :param title: the window's caption (the task's ``metadata["name"]``)
    :param fps: frames per second at most (the task's ``metadata["render_fps"]``)
    :param size: the longest side of the window, at most, in pixels
    """

    def __init__(self, title: str, fps: float, size: int = 800) -> None:
        self.title, self.fps, self.size = title, fps, size
        self._display = None
        self._clock = None

    def show(self, frame: np.ndarray) -> None:
        """Show one ``(height, width, 3)`` ``uint8`` frame."""
        import pygame  # only the "human" mode needs pygame

        if self._display is None:
            height, width = frame.shape[:2]
            scale = max(1, self.size // max(height, width))
            pygame.display.init()
            pygame.display.set_caption(self.title)
            self._display = pygame.display.set_mode((scale * width, scale * height))
            self._clock = pygame.time.Clock()
        surface = pygame.surfarray.make_surface(frame.transpose(1, 0, 2))  # pygame indexes (x, y)
        self._display.blit(pygame.transform.scale(surface, self._display.get_size()), (0, 0))
        pygame.event.pump()  # keeps the window responsive
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._display is not None:
            import pygame

            pygame.display.quit()
            self._display = None
