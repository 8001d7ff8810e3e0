"""The compare study: how do controllers rank across plant fidelities, vessels, scenarios and
Monte Carlo samples, and which change of fidelity changes the ranking."""
