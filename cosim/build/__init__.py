"""Building FMUs: a pythonfmu script into an FMU and its modelDescription fixed up
(:mod:`.fmubuild`), the model's modules compiled with Cython (:mod:`.fmucompile`), this
machine's C compiler and build cache (:mod:`.buildenv`), and a CSV file as a source FMU
(:mod:`.csvsource`). Generic: nothing here knows the Biglide.
"""
