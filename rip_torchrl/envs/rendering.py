"""Drawing the pendulum: the frames of the gymnasium env's `render()` and of rip-eval's swing-up GIF."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


class PendulumDrawing:
    """The arm seen from above and the pendulum seen along the arm, in one figure redrawn per state: the
    frames of the swing-up GIF and of the gymnasium env's `render()`."""

    def __init__(self, arm_length: float, pendulum_length: float, arm_travel: float,
                 size: tuple[float, float] = (7, 3.6)) -> None:  # fmt: skip
        """Lengths in m; `arm_travel` (rad) is drawn as dashed bounds either side of the arm."""
        self.arm_length, self.pendulum_length = arm_length, pendulum_length
        self.figure = Figure(figsize=size)
        top, side = self.figure.subplots(1, 2)
        top.set_title("arm, from above")
        side.set_title("pendulum, along the arm")
        for axis, extent in ((top, arm_length), (side, pendulum_length)):
            axis.set_xlim(-1.2 * extent, 1.2 * extent)
            axis.set_ylim(-1.2 * extent, 1.2 * extent)
            axis.set_aspect("equal")
            axis.set_xticks([])
            axis.set_yticks([])
        for bound in (arm_travel, -arm_travel):
            top.plot([0, 1.15 * arm_length * math.cos(bound)], [0, 1.15 * arm_length * math.sin(bound)], "k--", lw=0.6)
        (self.arm_line,) = top.plot([], [], "C0-", lw=4)
        (self.pendulum_line,) = side.plot([], [], "C3-o", lw=3, markevery=[1])
        side.plot([0], [0], "ko")
        self.label = self.figure.text(0.5, 0.02, "", ha="center")

    def draw(self, theta: float, phi: float, text: str = "") -> tuple:
        """Show the arm at `theta` and the pendulum at `phi` (rad); returns the changed artists."""
        self.arm_line.set_data([0, self.arm_length * math.cos(theta)], [0, self.arm_length * math.sin(theta)])
        # phi = 0 upright; +phi tilts the tip toward +theta motion (INTERFACES.md).
        self.pendulum_line.set_data(
            [0, self.pendulum_length * math.sin(phi)], [0, self.pendulum_length * math.cos(phi)]
        )
        self.label.set_text(text)
        return self.arm_line, self.pendulum_line, self.label

    def rgb(self) -> np.ndarray:
        """The figure as an RGB image, uint8 [height, width, 3]."""
        canvas = FigureCanvasAgg(self.figure)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()
