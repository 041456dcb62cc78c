"""Experiments: specs, the training loop, schedules, execution, train, reproduce and ablate."""
