"""Another git revision checked out beside this one, the baseline a bench measures in the same
run (``--against REV``)."""

from __future__ import annotations

import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def checked_out(root: Path, revision: str) -> Iterator[Path]:
    """``revision`` of the repository at ``root`` in a temporary git worktree, removed after."""
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(root), "worktree", "add", "--detach", "-q", str(base), revision],
            check=True,
        )
        try:
            yield base
        finally:
            subprocess.run(
                ["git", "-C", str(root), "worktree", "remove", "--force", str(base)], check=False
            )
