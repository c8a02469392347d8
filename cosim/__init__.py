"""Generic FMI 2.0 co-simulation master (Gauss-Seidel / Jacobi, multi-rate) and the ``cosim`` CLI.

The master library knows nothing of the Biglide: it runs any FMI 2.0 co-simulation FMUs.
"""

__version__ = "0.1.0"
