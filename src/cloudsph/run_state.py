"""The typed state of a run: everything a run needs to continue, as dataclasses of arrays.

:class:`RunState` holds the particles, the time, the box, the integrator's state, the sink state
(or None when the run has no sinks), the frozen EOS parameters of the run and the driver's
counters. Checkpoints serialise it field by field (:mod:`cloudsph.io.checkpoint`), so a resumed
run continues from bitwise the same numbers.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cloudsph.boundaries import Box
from cloudsph.state import GasParticles, SinkParticles

if TYPE_CHECKING:  # imported on use: a free-drift run never loads the SPH engine
    from cloudsph.integrate.sink_step import SinkIntegratorState
    from cloudsph.integrate.stepper import IntegratorState
    from cloudsph.sph.eos import EOSParams


@dataclass
class Counters:
    """The driver's bookkeeping, saved in every checkpoint.

    step : block steps taken; snapshot_index : index of the next numbered snapshot;
    diagnostics_offset, sinks_offset : byte lengths of diagnostics.csv and sinks.csv at the
    checkpoint (the tables are cut back to them on resume); wall_s : wall-clock seconds so far.
    """

    step: int = 0
    snapshot_index: int = 0
    diagnostics_offset: int = 0
    sinks_offset: int = 0
    wall_s: float = 0.0


@dataclass
class SinkRunState:
    """Sinks of a run that integrates them (thesis §4.2.4).

    integrator : the sink integrator's state (levels, accelerations, potentials, counts)
    radius : R_sink [pc], fixed at the start (eq. 4.23 or ``sinks.radius_pc``)
    density : rho_sink [Msun / pc^3], fixed at the start
    """

    integrator: SinkIntegratorState
    radius: float
    density: float


@dataclass
class RunState:
    """Everything a run needs to continue.

    gas, sinks : the particles (code units: pc, Msun, G = 1); sinks empty without sinks
    time : code time
    box_size, box_lo : periodic box sides (0 on open axes) and lower corner [pc]
    integrator : the SPH integrator's state (None for the stand-in free-drift problem)
    sink : :class:`SinkRunState` when the run integrates sinks (it may have none yet), else None
    eos : the run's equation of state, frozen at the start (a problem may pin fields, e.g.
        Sod's gamma); None for problems without one
    counters : :class:`Counters`; rng_state : the numpy Generator's bit-generator state
    problem_data : a problem's own arrays by name (e.g. ``slab_mode``'s per-particle gravity
        defect), saved in checkpoints like every other field; empty for most problems
    """

    gas: GasParticles
    sinks: SinkParticles
    time: float
    box_size: np.ndarray
    box_lo: np.ndarray = field(default_factory=lambda: np.zeros(3))
    integrator: IntegratorState | None = None
    sink: SinkRunState | None = None
    eos: EOSParams | None = None
    counters: Counters = field(default_factory=Counters)
    rng_state: dict = field(default_factory=dict)
    problem_data: dict = field(default_factory=dict)

    @property
    def has_sinks(self) -> bool:
        """The run integrates sinks (it may have none yet)."""
        return self.sink is not None

    @property
    def box(self) -> Box:
        periodic = tuple(bool(s > 0) for s in self.box_size)
        return Box(lo=tuple(float(x) for x in self.box_lo), size=tuple(float(s) for s in self.box_size),
                   periodic=periodic)

    def copy(self, reuse: RunState | None = None) -> RunState:
        """An independent copy (the last good state kept for a crash dump).

        ``reuse``: an earlier copy that is no longer needed; its arrays are overwritten in place
        where shape and dtype still match (no allocation, no page faults: the step loop keeps the
        last good state this way at the cost of one memory copy of the arrays), and replaced by
        copies where they do not (after accretion removed gas). The result equals
        ``copy.deepcopy(self)`` field by field."""
        if reuse is None or reuse is self:
            return copy.deepcopy(self)
        return _copy_into(reuse, self)


def _copy_into(dst, src):
    """``src`` copied, reusing the arrays of ``dst`` (same structure) where they fit."""
    if isinstance(src, np.ndarray):
        if (isinstance(dst, np.ndarray) and dst.shape == src.shape and dst.dtype == src.dtype
                and dst.flags.writeable and dst is not src):
            np.copyto(dst, src)
            return dst
        return src.copy()
    if dataclasses.is_dataclass(src) and not isinstance(src, type):
        if type(dst) is not type(src) or src.__dataclass_params__.frozen:
            return copy.deepcopy(src)
        for f in dataclasses.fields(src):
            setattr(dst, f.name, _copy_into(getattr(dst, f.name), getattr(src, f.name)))
        return dst
    if isinstance(src, dict):
        old = dst if isinstance(dst, dict) else {}
        return {k: _copy_into(old.get(k), v) for k, v in src.items()}
    return copy.deepcopy(src)


#: every class a checkpoint may contain: name -> module (the checkpoint reader builds nothing else)
SERIALISABLE = {
    "RunState": __name__, "Counters": __name__, "SinkRunState": __name__,
    "GasParticles": "cloudsph.state", "SinkParticles": "cloudsph.state",
    "IntegratorState": "cloudsph.integrate.stepper", "RK2BlockState": "cloudsph.integrate.stepper",
    "SinkIntegratorState": "cloudsph.integrate.sink_step",
    "EOSParams": "cloudsph.sph.eos",
}


def serialisable_class(name: str) -> type:
    """The class of :data:`SERIALISABLE` called ``name`` (KeyError for any other name)."""
    return getattr(importlib.import_module(SERIALISABLE[name]), name)
