"""What a run leaves behind: the log layout, metrics and figures.

This file imports nothing: every module is imported by its full name."""
