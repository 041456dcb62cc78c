"""The streaming trials engine, eligibility traces, visit counts and the compiled control step."""
