"""The warehouse digital twin: built-in and generated warehouses, fleets, simulated workers."""

from ._generate import generate_warehouse

__all__ = ["generate_warehouse"]
