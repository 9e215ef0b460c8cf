"""Multi-goal experiment: infer the operator's goal among several, then guide there (thesis sec. 5.1)."""
