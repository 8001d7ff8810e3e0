"""The vessel library as a study: the listing and figures of each vessel, gains for other vessels,
the DP tuning cost, and the results page of every library vessel in four seas."""
