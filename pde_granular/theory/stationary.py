"""Stationary theory, Sec. II–III A (placeholder)."""
__all__ = []
