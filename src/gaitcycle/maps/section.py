"""Deprecated location of the section types: they live in ``gaitcycle.hybrid.section``.

A section is part of the problem's vocabulary (models and mechanics declare theirs), so it
sits in the innermost ring; this module re-exports it for one release.
"""

from ..hybrid.section import FullState, PostImpactSection, Section

__all__ = ["FullState", "PostImpactSection", "Section"]
