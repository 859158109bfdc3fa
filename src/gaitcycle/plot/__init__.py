"""Figures (matplotlib is imported only inside these modules, lazily)."""
