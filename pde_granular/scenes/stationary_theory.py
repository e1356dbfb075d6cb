"""Scenes (placeholder: filled by its issue)."""
