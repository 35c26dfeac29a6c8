"""The offline report of a blackboard run: its figures (``summary.json``) and pictures
(``mission.png``, ``written.png``), from its recording (``report.py`` is the entry point)."""
