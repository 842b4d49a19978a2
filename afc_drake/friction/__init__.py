"""Friction compensation: the sliding variable, the adaptive LuGre compensator, identification."""
