"""Shared geometry: capsule distances (one copy for the hierarchy and the leaf binding) and
per-vertex tangents (one copy for the export and the viewer)."""
