"""Speed and fidelity benchmarks (`vaf bench NAME`): medians, p99, ratios, MET/MISSED against targets."""
