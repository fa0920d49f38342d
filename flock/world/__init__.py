"""The boids world as pure functions: spaces, the numpy reference, numba kernels, dynamics, experts.

This layer imports only the config, numpy and numba, so anyone can embed the world.
"""
