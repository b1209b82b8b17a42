"""Compiled kernels (numba) for everything in the MVN tick that is not Pinocchio.

numba is imported only when a kernel is first used, never by ``import zdpin``.
"""
