"""The exceptions of the mathematics side."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario: the dotted key, the value found and why."""

    key: str
    value: object
    reason: str

    def __str__(self) -> str:
        shown = repr(self.value)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        return f"{self.key} = {shown}: {self.reason}"


class ScenarioError(ValueError):
    """A scenario that cannot be run; carries every problem found, not just the first."""

    def __init__(self, problems: list[Problem], source: str = "scenario"):
        self.problems = list(problems)
        self.source = source
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s)\n{lines}")


class DivergenceError(ArithmeticError):
    """The integration blew up (non-finite or exploding state); nothing is written."""

    def __init__(self, agent: int, tick: int, time: float, detail: str):
        self.agent, self.tick, self.time = agent, tick, time
        super().__init__(
            f"integration diverged for follower {agent} at tick {tick} (t = {time:.6g} s): {detail}; "
            "use more substeps, time.adaptive = true, or time.integrator = \"rk4\"")
