"""Trunk segmentation (welding, components, skeletons) and the branch hierarchy (paper §5.1.1)."""
