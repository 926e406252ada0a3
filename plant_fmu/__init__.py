"""HeartLander physiological motion phantom, robot, tracker and operator: plain numpy models."""
