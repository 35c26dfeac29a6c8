"""Recording sessions as MCAP: record, taps and their merge, info, replay, plot (the export for
Foxglove is :mod:`genomz.foxglove.export`).

Each concern is a module of its own, imported by what needs it (a process that records through
a tap loads neither the MCAP writer nor the readers): :mod:`~genomz.record.writer` (the
subscribing :class:`~genomz.record.writer.Recorder` and the session writer),
:mod:`~genomz.record.tap` and :mod:`~genomz.record.merge`, :mod:`~genomz.record.reader`, and
the file layout in :mod:`~genomz.record.layout`. The ``genomz`` command's recording verbs are
in :mod:`genomz.cli.record`.
"""
