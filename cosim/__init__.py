"""vessel-cosim: FMI co-simulation of marine surface vessels and their discrete controllers."""
__version__ = "0.1.0"
