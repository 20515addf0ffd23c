"""Control laws of one's own, for examples/your_own_law.py (a package, so workers import it)."""
