"""Participants: simulated people (optimal, noisy, biased, a population of them) and the
path by which a real person's push reaches the robot."""
