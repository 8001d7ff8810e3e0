"""The figures every study draws: one style, labels with units, atomic PNG writes; time series
of runs, bars and heat maps, and `vessel-cosim plot`, which redraws a result folder's figures
from its files."""
