"""Stage 5: refinement of the network's joints: the pose prior fit (Eq. 1), the shape of an unknown dog,
mesh-to-point-cloud alignment."""
