"""The study layer: study files, finished experiments, claims and their verdicts, statistics, curves and plots."""
