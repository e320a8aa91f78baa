"""Stage 4, signatures: histograms and spectra of one shape, and the distances between them.

``descriptors`` (distance histograms, the spectrum signature, their kinds), ``emd`` (earth
mover's distance between histograms).
"""
