"""The one error of a scenario that cannot be used (a file, an override, an option), with
every problem it has, each as ``field.path: message``."""

from __future__ import annotations

from pathlib import Path

__all__ = ["ScenarioError"]


class ScenarioError(Exception):
    """A scenario file that cannot be used; ``problems`` lists every one (path: message)."""

    def __init__(self, file: Path, problems: list[str]) -> None:
        self.file = file
        self.problems = problems
        super().__init__(f"{file}: " + "; ".join(problems))

    def render(self) -> str:
        lines = [f"{self.file}: {len(self.problems)} problem(s)"]
        lines += [f"  {self.file}: {p}" for p in self.problems]
        return "\n".join(lines)
