"""Experiment 1 (thesis sec. 4.3): the known-goal campaign, VAF vs IAF-L/M/H: its trials, configuration, runner, tables, metrics, figures and summary."""
