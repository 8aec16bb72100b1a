"""Behavior primitives (sweep, push, transport): parameter spaces and scene state."""
