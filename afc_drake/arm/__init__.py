"""The arm's task-space law of Fig. 4."""
