"""A small linear bond-graph engine (pure numpy; no ROS).

Build a :class:`BondGraph` from elements (:class:`Se`, :class:`Sf`, :class:`MSe`, :class:`MSf`,
:class:`C`, :class:`I`, :class:`R`, :class:`TF`, :class:`GY`, :class:`Zero`, :class:`One`,
:class:`IField`) joined by directed bonds, then :meth:`BondGraph.state_space` assigns causality
(SCAP, :mod:`.causality`) and generates ``x' = A x + B u``, ``y = C x + D u``
(:mod:`.equations`) as a :class:`suspension_sim.lti.StateSpace` with named states (momenta on I,
displacements on C), inputs and outputs.

Nonlinear elements (:mod:`.nonlinear`: :class:`MTF`, :class:`MGY`, laws ``OneSidedLaw``,
``SpringLaw``, ``DamperLaw``) and :func:`nonlinear_model`: ``x' = f(x, u)`` with named states
from the same causality and bond relations, and the exact affine model of each regime.
"""
from .causality import CausalityReport, assign_causality
from .elements import (C, GY, I, IField, LinearFieldLaw, LinearLaw, MSe, MSf, One, R, Se, Sf,
                       TF, Zero)
from .equations import state_space
from .graph import Bond, BondGraph, Output
from .nonlinear import (MGY, MTF, DamperLaw, NonlinearModel, OneSidedLaw, SpringLaw,
                        nonlinear_model)

__all__ = ['BondGraph', 'Bond', 'Output', 'Se', 'Sf', 'MSe', 'MSf', 'C', 'I', 'R', 'TF', 'GY',
           'Zero', 'One', 'IField', 'LinearLaw', 'LinearFieldLaw', 'assign_causality',
           'CausalityReport', 'state_space', 'MTF', 'MGY', 'OneSidedLaw', 'SpringLaw',
           'DamperLaw', 'NonlinearModel', 'nonlinear_model']
