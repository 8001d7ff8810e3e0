"""FMU-side script of an exported controller (PythonFMU, FMI 2.0 co-simulation).

:func:`cosim.export.export_controller` bundles this script with the ``controllers`` package and
the parts of ``cosim`` it imports, plus two resource files that configure it:

* ``controller_gains.toml``: a gains file (:func:`controllers.save_gains`: law, gains, options);
* ``controller_export.json``: ``{"step": T}`` and free-text provenance.

Variables (value references in this order)
------------------------------------------
* inputs ``u_d v_d r_d`` (m/s, m/s, rad/s; reference at t_k), ``u_d_next v_d_next r_d_next``
  (reference at t_k+1, used by ``reference = "preview"``), ``u v r`` (measured): exactly
  :attr:`controllers.SlidingModeController.inputs`;
  with ``tde_input = "delivered"`` also ``tau_X_delivered tau_Y_delivered tau_N_delivered`` (the
  force the plant delivered, sampled at t_k: an output of the plant FMU; the TDE takes the mean of
  the samples at t_k-1 and t_k, docs/controllers.md);
* outputs ``tau_X tau_Y tau_N`` (N, N, N.m), each depending directly on the nine reference and
  velocity inputs (not on the delivered force);
* parameters (fixed): the gains' diagonals in gene order (DSTA: ``K_p_u .. Omega_2_r``, 15 reals;
  DSMR: ``K_p_u .. epsilon_r``, 9 reals), ``T`` (s), ``nominal`` (``paper|diagonal|full``),
  ``tde_order`` (0, 1, 2), ``reference`` (``preview|causal``), ``tde_input``
  (``commanded|delivered``, fixed by the ports). Their start values are the exported configuration.

``doStep(t_k, T)`` calls the controller's own ``step`` (:mod:`controllers.base`): it reads the
inputs at t_k and writes tau(k), held over [t_k, t_k+1) (see :mod:`cosim.export.slave_fmu`).
"""
from __future__ import annotations

import json
from pathlib import Path

from controllers import CONTROLLERS, GAINS_TYPES, load_gains, make_controller
from cosim.export.slave_fmu import SlaveFMU

GAINS_FILE = "controller_gains.toml"
EXPORT_FILE = "controller_export.json"

# units of each gain field (the gains' docstrings in controllers/gains.py); "" = dimensionless
_GAIN_UNITS = {"Omega_1": "1/s", "Omega_2": "1/s", "q": "1/s"}


class VesselController(SlaveFMU):
    """A TDE-based discrete sliding-mode controller (DSTA or DSMR) as an FMI 2.0 CS FMU."""

    author = "vessel-cosim"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        resources = Path(self.resources)
        law, gains, options = load_gains(resources / GAINS_FILE)
        self._design = options.pop("design", None)
        if self._design is not None:
            options["nominal"] = self._design.label
        export = json.loads((resources / EXPORT_FILE).read_text(encoding="utf-8"))
        self.law = law
        self.step_size = float(export["step"])
        self.description = (f"{law.upper()} with TDE (vessel-cosim controllers package, docs/controllers.md), "
                            f"exported as {export.get('label', law)!r}")
        cls = CONTROLLERS[law]
        self._tde_input = options.get("tde_input", "commanded")
        # the TDE filter's time constant goes with the gains it was chosen with (not a parameter)
        self._tde_filter = options.get("tde_filter", 0.0)
        probe = make_controller(gains, tde_input=self._tde_input)      # its ports for this TDE input
        self.declare_ports(probe.inputs, cls.outputs, cls.feedthrough)
        gtype = GAINS_TYPES[law]
        self._genes = gtype.GENE_NAMES
        for gene, value in zip(gtype.GENE_NAMES, gains.to_vector()):
            field = gene.rsplit("_", 1)[0]
            self.parameter(gene, float(value), _GAIN_UNITS.get(field, ""),
                           f"diagonal entry of {field} for DOF {gene.rsplit('_', 1)[1]}")
        self.parameter("T", self.step_size, "s", "sampling time (the only accepted communication step)")
        self.parameter("nominal", options["nominal"],
                       description="nominal model (M_hat, D_hat): paper|diagonal|full"
                       + (f"|{self._design.label} (the exported design model)" if self._design else ""))
        self.parameter("tde_order", int(options["tde_order"]), description="TDE order: 0 (off), 1, 2")
        self.parameter("reference", options["reference"], description="v_d+ in the law: preview (v_d(k+1)) or causal (v_d(k))")
        self.parameter("tde_input", self._tde_input,
                       description="the force eq. 14 uses: commanded (the paper) or delivered (the inputs *_delivered)")

    def build_slave(self):
        # T may have been changed by the master: the doStep check follows it
        self.step_size = float(self.T)
        gains = GAINS_TYPES[self.law].from_vector([getattr(self, g) for g in self._genes])
        design = self._design if self._design is not None and self.nominal == self._design.label else None
        ctrl = make_controller(gains, T=self.step_size, nominal=None if design else self.nominal,
                               tde_order=int(self.tde_order), reference=self.reference, design=design,
                               tde_input=self._tde_input, tde_filter=self._tde_filter, name=self.instance_name)
        if self._tde_input == "delivered":
            ctrl.configure("delivered", delivered_mean=True)     # a plant FMU's output, sampled at t_k
        return ctrl
