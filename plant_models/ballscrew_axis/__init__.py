"""Ball-screw feed-axis plant (servo drive, encoder, noise, impact profiles).

Not built yet: see the plant issue.  The package exists so the layout and the
unique bundled name are fixed.
"""
