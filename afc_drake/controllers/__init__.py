"""The controller diagrams: the Fig. 2 blocks wired into one Diagram per controller kind.

This file imports nothing: every module is imported by its full name."""
