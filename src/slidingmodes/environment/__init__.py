"""Environment models: contacts, load cells and (in later modules) operators."""

from .contact import UnilateralSpring

__all__ = ["UnilateralSpring"]
