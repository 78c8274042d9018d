"""COG (clouds of oriented gradients) + point-density + normal features of cuboid hypotheses."""
