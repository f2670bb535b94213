"""mothfit: learn a navigation policy from hawkmoth flight data and refine it for drones.

Implements Zhu, Ataei, Liu, Munk, Daniel & Paschalidis, "Learning from animals: How to
Navigate Complex Terrains" (PLOS Comput. Biol.), with the conventions of the authors'
published analysis (see ``docs/conventions.md``).
"""

__version__ = "0.1.0"
