"""Drake systems-framework helpers every block may use: port declarations, sample-and-hold."""
