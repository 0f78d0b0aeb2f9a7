"""The trainer's progress bar: of whichever limit ends the call first, with that limit's ETA."""

from __future__ import annotations

import time
from typing import IO, Any

from tqdm.auto import tqdm


class TrainingProgress:
    """Without a time budget, a bar of the stage's iterations. With one, a bar of seconds whose
    end is the budget or, where the remaining iterations at the mean pace so far take less,
    that estimate; the postfix gives the iteration count and which limit the bar shows."""

    def __init__(
        self,
        *,
        stage: str,
        iteration: int,
        stop_at: int,
        budget_s: float | None,
        enabled: bool = True,
        file: IO[str] | None = None,
    ) -> None:
        self.budget_s = budget_s
        self.stop_at = stop_at
        self._first_iteration = iteration
        self._started = time.perf_counter()
        common: dict[str, Any] = dict(disable=not enabled, dynamic_ncols=True, mininterval=1.0,
                                      desc=stage, file=file)  # fmt: skip
        if budget_s is None:
            self.bar = tqdm(total=stop_at, initial=iteration, unit="it", **common)
        else:
            self.bar = tqdm(total=round(budget_s, 1), unit="s", bar_format=(
                "{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} s "
                "[{elapsed}<{remaining}{postfix}]"
            ), **common)  # fmt: skip

    def limit(self, iteration: int) -> str:
        """``"budget"`` or ``"iterations"``: which limit the call reaches first at today's pace."""
        if self.budget_s is None:
            return "iterations"
        done = iteration - self._first_iteration
        if done <= 0:
            return "budget"
        spent = time.perf_counter() - self._started
        left_s = (self.stop_at - iteration) * spent / done
        return "iterations" if spent + left_s < self.budget_s else "budget"

    def update(self, iteration: int, postfix: dict[str, str]) -> None:
        """After ``iteration`` finished; ``postfix``: the figures to show beside the bar."""
        if self.budget_s is None:
            self.bar.update(iteration - self.bar.n)
            self.bar.set_postfix(postfix, refresh=False)
            return
        spent = time.perf_counter() - self._started
        limit = self.limit(iteration)
        if limit == "iterations":
            done = iteration - self._first_iteration
            end_s = spent + (self.stop_at - iteration) * spent / done
        else:
            end_s = self.budget_s
        self.bar.total = round(end_s, 1)
        postfix = {"it": f"{iteration}/{self.stop_at}", "ends on": limit, **postfix}
        self.bar.set_postfix(postfix, refresh=False)
        self.bar.update(min(spent, end_s) - self.bar.n)

    def close(self) -> None:
        self.bar.close()
