"""The step controller every stepping loop uses: grow after an easy step, shrink after a
refused one, bounded below and above, with the failures counted."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Optional


@dataclass
class StepController:
    """The step size h of a walk (a scan's sub-steps, the tracer's held displacement and free
    value, a fold curve's march and arclength).

    `accept(grow)` after a step taken: h grows by `grow` (up to h_max) if asked, and the
    consecutive failures reset. `reject()` after a refused step: h shrinks by `shrink`, and both
    the consecutive `failures` and the total `rejections` count it. `exhausted`: |h| fell below
    h_min, or the rejections exceed max_rejections. h may carry a sign (a downward scan's
    sub-step); h_min and h_max bound its size.

    `recall` (a fraction, e.g. 0.9; None: off): a refused step caps later steps at that fraction
    of its size, the cap rising by `recall_growth` per step taken. Without it a walk whose largest
    workable step changes slowly grows back past it and is refused every few steps (a fold
    curve's arclength: 10 of 33 steps refused)."""
    h: float
    h_min: float = 0.0
    h_max: float = math.inf
    grow: float = 1.5
    shrink: float = 0.5
    max_rejections: Optional[int] = None
    recall: Optional[float] = None
    recall_growth: float = 1.1
    cap: float = math.inf      # (with recall) the bound a refused step left, rising per step taken
    failures: int = 0          # refused since the last accepted step
    rejections: int = 0        # refused in all

    def accept(self, grow: bool = True) -> None:
        if grow:
            self.h = math.copysign(min(self.grow * abs(self.h), self.h_max, max(self.cap, abs(self.h))), self.h)
        self.cap *= self.recall_growth
        self.failures = 0

    def reject(self) -> None:
        if self.recall is not None:
            self.cap = self.recall * abs(self.h)
        self.h *= self.shrink
        self.failures += 1
        self.rejections += 1

    @property
    def exhausted(self) -> bool:
        return abs(self.h) < self.h_min or (self.max_rejections is not None and self.rejections > self.max_rejections)

    def reset(self, h: float) -> None:
        """A fresh start at h (e.g. after a switch of control)."""
        self.h, self.failures = h, 0

    def state(self) -> dict:
        return asdict(self)
