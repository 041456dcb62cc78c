"""The commands beyond training: render, validate, bench, plan, plot, compare, transfer, and the docs reference."""
