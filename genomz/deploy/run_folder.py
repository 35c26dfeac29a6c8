"""The run folder: private to its owner, writable, and holding no earlier run's recording."""

from __future__ import annotations

import os
from pathlib import Path

from genomz.deploy.specs import RecordSpec
from genomz.record.stop_notice import disk_error_text
from genomz.record.tap import TAP_SUFFIX

__all__ = ["make_private_dir", "why_unusable"]


def make_private_dir(path: Path) -> None:
    """The run folder, 0700: only its owner may list or read it. One that already holds files
    keeps its mode (``--run-dir .`` must not lock the user's own folder)."""
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    if not any(path.iterdir()):
        path.chmod(0o700)


def why_unusable(run_dir: Path, rec: RecordSpec | None) -> str | None:
    """Before anything starts: why a run folder that cannot be written, or that holds an earlier
    run's recording or taps (they would be mixed into this one's), is refused, in one line;
    None for a usable one (made, when it was not there)."""
    recording = rec is not None and rec.enabled
    try:
        make_private_dir(run_dir)
        probe = run_dir / f".genomz-write-test-{os.getpid()}"
        try:
            with open(probe, "wb") as f:
                f.write(b"\0")
        finally:
            probe.unlink(missing_ok=True)
    except OSError as e:
        return f"launch failed: the run folder {run_dir} cannot be written: {disk_error_text(e)}"
    earlier = [p.name for p in sorted(run_dir.glob(f"*{TAP_SUFFIX}"))]
    if recording and (run_dir / rec.path).exists():
        earlier.insert(0, rec.path)
    if recording and earlier:
        return (f"launch failed: the run folder {run_dir} holds an earlier run's recording "
                f"({', '.join(earlier[:3])}): give another --run-dir, or move them away")
    return None
