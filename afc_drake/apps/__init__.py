"""The console programs (afc-simulate, afc-compare, afc-identify, afc-sweep, afc-lcm-*).

This file imports nothing: every module is imported by its full name."""
