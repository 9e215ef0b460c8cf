"""Reference returns of the Gymnasium environment (the IAF presets and the VAF as fixed policies)."""
