"""motionstyle: learn motion style synthesis from Laban Effort ratings."""

__version__ = "0.1.0"
