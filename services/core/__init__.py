"""The bottom layer: grid and inflation, line checks, the motion model (eq. 4), robot limits.

Every other package may import it; it imports nothing of the project (tests/test_architecture.py).
"""
