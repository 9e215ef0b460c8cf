"""What every sweep shares: where trials run (executors), the resumable keyed table, table IO, configuration files."""
