"""robustpi: design toolbox for the nonlinear robust PI controller.

The controller of Aguilar-Ibañez et al. [1]_,
u = -kp*S_M1[gamma(L*y)] + S_M2[z], dz/dt = -kd*S_M1[gamma(L*y)], (13).

The top level holds the gains (:class:`RobustPIGains`), the nonlinearities of
the law (:func:`sat`, :class:`Gamma` of (4) with a :class:`Sigmoid`) and the
uncertain parameters (:class:`UncertainReal`); the modules hold the rest:
plant and controller blocks (``control.NonlinearIOSystem`` factories) in
:mod:`robustpi.plants` and :mod:`robustpi.controllers`, the paper's conditions
and bounds in :mod:`robustpi.tuning`, the one simulation front door
:func:`simulate` (with :func:`interconnect` for sampled-data loops) and the
robust verification over an uncertainty set in :mod:`robustpi.verification`,
the digital implementation in :mod:`robustpi.digital` and :mod:`robustpi.codegen`,
the design workflow in :mod:`robustpi.design`, and the paper's examples in
:mod:`robustpi.paper`.

References
----------
.. [1] C. Aguilar-Ibañez, J. A. Mendoza-Mendoza, M. S. Suarez-Castanon and J. Davila,
       "A nonlinear robust PI controller for an uncertain system", *Int. J. Control*
       87(5), 1094-1102, 2014, doi:10.1080/00207179.2013.868606.

Examples
--------
>>> import robustpi as rp
>>> gains = rp.RobustPIGains(kp=3, kd=1, L=50, M1=3, M2=2,
...                          gamma=rp.Gamma(rp.ARCTAN, beta0=1, beta1=1, kappa=0.5))
>>> bool(rp.tuning.check_conditions(gains, rbar=1.5))      # conditions (14) hold
True
>>> print(f"{rp.tuning.ultimate_bound(gains, 1.5):.6f}")    # y_bar of (16)
0.009666
"""

from . import (
    blockinfo,
    codegen,
    controllers,
    design,
    digital,
    discontinuous,
    display,
    ensemble,
    hurwitz,
    metrics,
    paper,
    plants,
    records,
    reference,
    simulation,
    tuning,
    uncertainty,
    verification,
)
from ._version import __version__ as __version__
from .digital import discretize
from .gains import RobustPIGains
from .interconnection import interconnect
from .nonlinearities import ALGEBRAIC, ARCTAN, TANH, Gamma, Sigmoid, sat
from .simulation import simulate
from .uncertainty import UncertainReal, UncertainSet

__all__ = [
    "ALGEBRAIC",
    "ARCTAN",
    "TANH",
    "Gamma",
    "RobustPIGains",
    "Sigmoid",
    "UncertainReal",
    "UncertainSet",
    "blockinfo",
    "codegen",
    "controllers",
    "design",
    "digital",
    "discontinuous",
    "discretize",
    "display",
    "ensemble",
    "hurwitz",
    "interconnect",
    "metrics",
    "paper",
    "plants",
    "records",
    "reference",
    "sat",
    "simulate",
    "simulation",
    "tuning",
    "uncertainty",
    "verification",
]
