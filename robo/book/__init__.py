"""The book glue: chapters declared as data, what a chapter notebook calls, the scorecard, prose, plots and
``robo reproduce``. Nothing outside this package and :mod:`robo.cli` imports it."""
