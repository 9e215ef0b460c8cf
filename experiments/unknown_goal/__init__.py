"""Experiment 2 (thesis sec. 4.4): goals the operator cannot see."""
