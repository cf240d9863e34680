"""Shared geometry: capsule distances (one copy for the hierarchy and the leaf binding)."""
