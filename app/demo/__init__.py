"""The demo corpus the repository generates itself.

A procedural articulated figure (:mod:`app.demo.figure`) performs a phrase of five actions;
twelve virtual performers (:mod:`app.demo.corpus`) differ in timing, amplitude and
smoothness, the shape of the paper's 12 dancers x 5 fragments. Pure numpy + ``app.motion``.
"""
