"""What the commands compute, one subpackage per study.

``reproduce`` the paper's reproduction; ``compare`` controllers across fidelities, vessels, seas and
Monte Carlo samples; ``tuning`` the gains' search; ``analysis`` the linearised analyses; ``designs``
the design model a controller is built on (and ``identify``); ``vessels`` the vessel library and its
results; ``systems`` system files as other tools write them; ``runs`` what a set of runs writes;
``figures`` the figures all of them draw. docs/architecture.md lists every module's job.
"""
