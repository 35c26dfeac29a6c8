"""Robustness of the recording readers: damaged and truncated MCAP files through `genomz info`
and `genomz export`, as a user types them (the verbs' own code, run in this process).

    .venv/bin/python benchmarks/doors/recording.py [--quick] [--attempts N] [--seed S]

The corpus is a real recording made by the project's own writer (tests/record_support.py): ten
chunks of 60 messages, closed properly. Cases:

- ``single bit flip``: one random bit of the file flipped;
- ``footer + chunk length``: one bit of the footer area (its record or the closing magic) and
  one of a chunk's length field flipped (the pair that once read as a file cut short);
- ``two random bits``: two bits flipped anywhere;
- ``truncation``: the file cut at a random offset past its magic.

An attempt is held when both verbs report damage (exit 1; 2 for a file that no longer starts
with MCAP's magic, which export refuses as input), or read every message exactly as recorded,
or, for a truncation, say "not closed" with every message before the cut and exit 0. It is
breached when a verb exits 0 with messages lost or changed, or calls a plain truncation damage;
crashed when a verb raises. Prints one line per case, then one JSON line.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import random
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
sys.path.insert(0, str(ROOT))

from genomz.cli import main as genomz_main  # noqa: E402

FAMILY = "recording"
ATTEMPTS = 500
QUICK_ATTEMPTS = 50


def _record_support():
    """tests/record_support.py, by path (the writer's corpus and where its records lie)."""
    spec = importlib.util.spec_from_file_location("record_support", ROOT / "tests" / "record_support.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


support = _record_support()


def _verb(*argv: str) -> tuple[int, str]:
    """Exit code and stdout of ``genomz ARGV`` run here (stderr dropped: the JSON says it)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = genomz_main(list(argv))
    return code, out.getvalue()


class _Case:
    """One case's tally: held, breached, crashed, and what was seen."""

    def __init__(self, name: str):
        self.name, self.held, self.breached, self.crashed = name, 0, 0, 0
        self.seen: dict[str, int] = {}
        self.lost: list[int] = []
        """Of each attempt read with messages lost and exit 0, how many."""

    def count(self, outcome: str, what: str) -> None:
        setattr(self, outcome, getattr(self, outcome) + 1)
        self.seen[what] = self.seen.get(what, 0) + 1

    def count_lost(self, lost: int, of: int) -> None:
        self.lost.append(lost)
        self.count("breached", f"exit 0 with messages lost (of {of})")

    def row(self) -> dict:
        seen = sorted(self.seen.items(), key=lambda kv: -kv[1])
        detail = ", ".join(f"{n} {what}" for what, n in seen)
        if self.lost:
            detail += f"; lost {min(self.lost)}..{max(self.lost)} messages"
        return {"family": FAMILY, "case": self.name, "attempts": self.held + self.breached + self.crashed,
                "held": self.held, "breached": self.breached, "crashed": self.crashed, "detail": detail}


class _Corpus:
    def __init__(self, folder: Path):
        self.folder = folder
        self.original = support.make_recording(folder / "original.mcap")
        self.data = self.original.read_bytes()
        self.messages, _, _ = support.read_everything(self.original)
        records = support.top_level_records(self.data)
        footer = next(offset for offset, opcode, _ in records if opcode == support.FOOTER)
        self.footer_area = list(range(footer, len(self.data)))
        self.chunk_lengths = [offset + 1 + i for offset in support.chunk_offsets(self.data) for i in range(8)]

    def judge(self, data: bytes, case: _Case, cut: int | None = None) -> None:
        """Run info and export on ``data``; ``cut``: where a plain truncation cut the file."""
        path, out = self.folder / "attempt.mcap", self.folder / "attempt.json.mcap"
        path.write_bytes(data)
        try:
            info_code, info_out = _verb("info", str(path), "--json")
            export_code, _ = _verb("export", str(path), "-o", str(out), "--force")
        except Exception as e:  # noqa: BLE001 -- a traceback is what this counts
            case.count("crashed", f"raised {type(e).__name__}")
            return
        codes = {info_code, export_code}
        if cut is None:
            self._judge_damaged(path, codes, case)
        else:
            self._judge_cut(path, codes, info_out, cut, case)

    def _judge_damaged(self, path: Path, codes: set[int], case: _Case) -> None:
        if codes <= {1, 2}:
            case.count("held", "damage, exit 1" if codes == {1} else "damage, exit 1 / not MCAP, exit 2")
        elif codes == {0} and support.read_everything(path)[0] == self.messages:
            case.count("held", "read whole")
        elif 0 in codes:
            case.count_lost(len(self.messages) - _as_recorded(support.read_everything(path)[0], self.messages),
                            len(self.messages))
        else:
            case.count("crashed", f"exit {sorted(codes)}")

    def _judge_cut(self, path: Path, codes: set[int], info_out: str, cut: int, case: _Case) -> None:
        expected = support.messages_before(self.data, cut)
        if codes != {0}:
            case.count("breached", f"a truncation called damage (exit {sorted(codes)})")
            return
        figures = json.loads(info_out)
        got, _, _ = support.read_everything(path)
        if figures["closed"] or figures["messages"] != expected or got != self.messages[:expected]:
            case.count_lost(expected - figures["messages"], expected)
        else:
            case.count("held", "not closed, every message before the cut")


def _as_recorded(got: list[tuple], messages: list[tuple]) -> int:
    """How many of the messages read first are as recorded."""
    return next((i for i, (a, b) in enumerate(zip(got, messages)) if a != b), min(len(got), len(messages)))


def _flipped(data: bytes, spots: list[int], rng: random.Random) -> bytes:
    damaged = bytearray(data)
    for at in spots:
        damaged[at] ^= 1 << rng.randrange(8)
    return bytes(damaged)


def run(quick: bool = False, attempts: int | None = None, seed: int = 26) -> list[dict]:
    """Runs every hostile case of the family against the real verbs, and cleans up."""
    n = attempts or (QUICK_ATTEMPTS if quick else ATTEMPTS)
    rng = random.Random(seed)
    cases = [_Case("single bit flip"), _Case("footer + chunk length"), _Case("two random bits"), _Case("truncation")]
    with tempfile.TemporaryDirectory(prefix="doors-recording-") as folder:
        corpus = _Corpus(Path(folder))
        data = corpus.data
        for _ in range(n):
            corpus.judge(_flipped(data, [rng.randrange(len(data))], rng), cases[0])
            spots = [rng.choice(corpus.footer_area), rng.choice(corpus.chunk_lengths)]
            corpus.judge(_flipped(data, spots, rng), cases[1])
            corpus.judge(_flipped(data, [rng.randrange(len(data)), rng.randrange(len(data))], rng), cases[2])
            cut = rng.randrange(support.MAGIC_BYTES, len(data))
            corpus.judge(data[:cut], cases[3], cut)
    return [case.row() for case in cases]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_ATTEMPTS} attempts a case")
    parser.add_argument("--attempts", type=int, help=f"attempts a case (default {ATTEMPTS})")
    parser.add_argument("--seed", type=int, default=26)
    args = parser.parse_args()
    rows = run(args.quick, args.attempts, args.seed)
    print(f"{'case':<24} {'attempts':>8} {'held':>6} {'breached':>8} {'crashed':>7}  detail")
    for r in rows:
        print(f"{r['case']:<24} {r['attempts']:>8} {r['held']:>6} {r['breached']:>8} {r['crashed']:>7}  {r['detail']}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
