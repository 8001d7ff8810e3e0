"""The paper's reproduction: Tables 4-7 and Figs. 6-17 computed and compared with the paper's
published values, which are kept apart as reference data."""
