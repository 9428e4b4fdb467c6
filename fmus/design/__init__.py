"""Offline robust design: sets, gains, invariant sets."""
