"""The papers' scoring: their tasks, the scenario that runs and measures them
(`rig scenario`), the results table, whether a scored window was real time,
the run's report (`rig report`) and the reproduction of both papers
(`rig reproduce`)."""
