"""The files a run's verdicts are written to (windows.csv, events.jsonl): written alike by replay and
by the daemon's recording, so below both."""
