"""The controller blocks of Fig. 2, one Drake LeafSystem per module, with the math they share.

This file imports nothing: every module is imported by its full name."""
