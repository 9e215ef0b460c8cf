"""The stability sweep of the minima of m and d, and the oscillation index it classifies with."""
