"""Ctrl-C during training, carrying what was saved so the CLI can say how to continue."""

from __future__ import annotations

from pathlib import Path


class TrainingInterrupted(KeyboardInterrupt):
    """A KeyboardInterrupt (so every ``except KeyboardInterrupt`` still sees it) whose text is
    the user's next step. ``at`` is the step or epoch the checkpoint at ``out`` holds, None
    when this run saved nothing there."""

    def __init__(self, out: str | Path | None, unit: str, at: int | None, total: int):
        self.out, self.unit, self.at, self.total = out, unit, at, total
        super().__init__(self.message())

    def message(self) -> str:
        if self.out is None:
            return "nothing was saved (no checkpoint path)"
        if self.at is None:
            return (
                f"no {self.unit} finished, nothing was saved to {self.out}; rerun the same "
                "command to start over"
            )
        return (
            f"checkpoint {self.out} saved at {self.unit} {self.at} of {self.total}; rerun the "
            "same command with --resume to continue it"
        )
