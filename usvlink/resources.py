"""One base for the project's resources: a context manager that closes on exit."""

from __future__ import annotations

from typing import Self


class Closing:
    """``with thing:`` returns the thing and calls ``thing.close()`` on the way out."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
