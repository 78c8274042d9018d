"""Plane and box geometry: convex polygon clipping and gravity-aligned cuboid overlaps."""
