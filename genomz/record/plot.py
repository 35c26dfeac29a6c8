"""``genomz plot``: time plots of recorded port fields, one panel per field (matplotlib, Agg).

A field is ``COMP/PORT`` followed by a path into the value: ``demo/Mobile.position``,
``arm/state.q.2`` (an integer picks an array element). A field that is an array of numbers is
drawn as one line per element. Time is the samples' source timestamps, from the first plotted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from genomz.record.reader import RecordingReader, recorded_ns
from genomz.transport import port_key, unpack_sample

__all__ = ["FieldSpec", "PlotError", "parse_field", "plot_fields"]

PANEL_HEIGHT_IN = 2.2
FIGURE_WIDTH_IN = 9.0


class PlotError(ValueError):
    """A field that names nothing, or holds no numbers."""


@dataclass(frozen=True)
class FieldSpec:
    text: str
    component: str
    port: str
    path: tuple[str, ...]

    def key(self, ns: str) -> str:
        return port_key(ns, self.component, self.port)


@dataclass
class _Series:
    times_s: list[float] = field(default_factory=list)
    values: list[float | list[float]] = field(default_factory=list)


def parse_field(text: str) -> FieldSpec:
    component, slash, rest = text.partition("/")
    port, _, path = rest.partition(".")
    if not slash or not component or not port:
        raise PlotError(f"{text!r}: expected COMP/PORT[.path], such as demo/Mobile.position")
    return FieldSpec(text, component, port, tuple(path.split(".")) if path else ())


def plot_fields(path: str | os.PathLike[str], fields: Sequence[str], output: str | os.PathLike[str],
                ns: str | None = None) -> dict[str, int]:
    """Draw ``fields`` of recording ``path`` into the image ``output``; points per field.
    The fields are in namespace ``ns``, or in the recorded one if ``ns`` has none of them."""
    specs = [parse_field(f) for f in fields]
    recorded = recorded_ns(path)
    series = _collect(path, specs, ns or recorded)
    if ns and ns != recorded and not any(s.values for s in series.values()):
        series = _collect(path, specs, recorded)
    for spec in specs:
        if not series[spec.text].values:
            raise PlotError(f"{spec.text}: no numeric samples in {os.fspath(path)}")
    _draw(specs, series, output)
    return {spec.text: len(series[spec.text].values) for spec in specs}


def _collect(path: str | os.PathLike[str], specs: list[FieldSpec], ns: str) -> dict[str, _Series]:
    by_key: dict[str, list[FieldSpec]] = {}
    for spec in specs:
        by_key.setdefault(spec.key(ns), []).append(spec)
    series = {spec.text: _Series() for spec in specs}
    for m in RecordingReader(path).messages():
        wanted = by_key.get(m.topic)
        if not wanted:
            continue
        try:
            timestamp_s, _, value = unpack_sample(m.message.data)
        except (ValueError, TypeError, OverflowError):
            continue  # not a sample: nothing to plot
        for spec in wanted:
            number = _numbers_at(value, spec.path)
            if number is not None:
                series[spec.text].times_s.append(timestamp_s)
                series[spec.text].values.append(number)
    return series


def _numbers_at(value: Any, path: tuple[str, ...]) -> float | list[float] | None:
    for step in path:
        if isinstance(value, dict):
            value = value.get(step)
        elif isinstance(value, list) and step.lstrip("-").isdigit() and -len(value) <= int(step) < len(value):
            value = value[int(step)]
        else:
            return None
    if _is_number(value):
        return float(value)
    if isinstance(value, list) and value and all(_is_number(v) for v in value):
        return [float(v) for v in value]
    return None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _draw(specs: list[FieldSpec], series: dict[str, _Series], output: str | os.PathLike[str]) -> None:
    t0 = min(s.times_s[0] for s in series.values())
    fig = Figure(figsize=(FIGURE_WIDTH_IN, PANEL_HEIGHT_IN * len(specs)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(specs), 1, sharex=True, squeeze=False)[:, 0]
    for ax, spec in zip(axes, specs):
        s = series[spec.text]
        times = [t - t0 for t in s.times_s]
        if isinstance(s.values[0], list):
            for i in range(len(s.values[0])):
                ax.plot(times, [v[i] if isinstance(v, list) and i < len(v) else float("nan")
                                for v in s.values], label=f"[{i}]")
            ax.legend(loc="upper right", fontsize="small")
        else:
            ax.plot(times, s.values)
        ax.set_ylabel(spec.text, fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time since first sample (source clock), s")
    fig.savefig(os.fspath(output))
