"""Run the physical models once per world: the ``models.parquet`` table every scheme reads.

For each world ``w`` in {chassis, cueing} (the real vehicle and the motion platform), with that
world's seat acceleration ``a_y, a_x`` and roll ``phi``:

- ``w_d`` [m], ``w_v`` [m/s], ``w_p_lat`` [Pa]: the extended trunk model (3.10, 3.9);
- ``w_p_lat_original`` [Pa]: the original trunk model (2.16, 2.17);
- ``w_p_star`` [Pa]: the haptic "driver integrated with the seat" pressure (4.4);
- ``w_p_star_filtered`` [Pa]: the same with ``a_y,drv`` low-pass filtered (4.5);
- ``w_f_vest`` [m/s^2]: the vestibular (otolith) filtered lateral specific force (3.13);

and ``chassis_p_lat_perceived``, ``cueing_p_lat_perceived`` [Pa]: W_hp (3.17) of each world's
extended-model pressure (the perceived reference, and the platform-only baseline).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import numpy as np
import pyarrow as pa

from importers.schema import WORLDS, Session
from schemes.models.adapters import FilterModel, HapticModel, TrunkModel
from schemes.models.parameters import FilterParameters, HapticParameters, TrunkParameters

__all__ = ["MODEL_COLUMNS", "WorldModelParameters", "compute_models", "world_models"]

MODEL_COLUMNS = (
    "t",
    *(
        f"{w}_{c}"
        for w in WORLDS
        for c in ("d", "v", "p_lat", "p_lat_original", "p_star", "p_star_filtered", "f_vest")
    ),
    "chassis_p_lat_perceived",
    "cueing_p_lat_perceived",
)
"""Columns of the models table, in order."""


def world_models(
    t: np.ndarray,
    ay: np.ndarray,
    ax: np.ndarray,
    roll: np.ndarray,
    trunk: TrunkParameters,
    haptic: HapticParameters,
    filters: FilterParameters,
    trunk_results: tuple[Any, Any] | None = None,
) -> dict[str, np.ndarray]:
    """Every model of one world, keyed without the world prefix.

    Parameters
    ----------
    t : array
        Uniform time [s].
    ay, ax : arrays
        The world's seat acceleration, lateral and longitudinal, gravity excluded [m/s^2].
    roll : array
        The world's roll angle [rad].
    trunk, haptic, filters : parameter sets
    trunk_results : (TrunkResult, TrunkResult), optional
        The extended and original trunk simulations when already computed.

    Returns
    -------
    dict
        ``d, v, p_lat, p_lat_original, p_star, p_star_filtered, f_vest, p_lat_perceived``.
    """
    if trunk_results is None:
        trunk_results = (
            TrunkModel(trunk).simulate(t, ay, ax, roll, variant="extended"),
            TrunkModel(trunk).simulate(t, ay, ax, roll, variant="original"),
        )
    ext, orig = trunk_results
    haptic_model = HapticModel(trunk, haptic)
    filter_model = FilterModel(filters)
    p_lat = np.asarray(ext.p_lat, dtype=np.float64)
    return {
        "d": np.asarray(ext.d, dtype=np.float64),
        "v": np.asarray(ext.v, dtype=np.float64),
        "p_lat": p_lat,
        "p_lat_original": np.asarray(orig.p_lat, dtype=np.float64),
        "p_star": np.asarray(haptic_model.pressure(ay, roll), dtype=np.float64),
        "p_star_filtered": np.asarray(
            haptic_model.pressure_filtered(t, ay, roll), dtype=np.float64
        ),
        "f_vest": np.asarray(filter_model.vestibular(t, ay, roll, trunk.g), dtype=np.float64),
        "p_lat_perceived": np.asarray(filter_model.tactile(t, p_lat), dtype=np.float64),
    }


class WorldModelParameters(Protocol):
    """The parameter sets the world models read (``replay.config.RunConfig`` has them)."""

    @property
    def trunk(self) -> TrunkParameters:
        """The trunk model (2.16, 3.10)."""

    @property
    def haptic(self) -> HapticParameters:
        """The haptic pressure low-pass (4.5)."""

    @property
    def filters(self) -> FilterParameters:
        """The perception filters (3.13, 3.17)."""


def compute_models(
    session: Session, config: WorldModelParameters, threads: int | None = None
) -> pa.Table:
    """The models table of a session (both worlds), see the module docstring.

    Parameters
    ----------
    session : Session
        Canonical session (``t``, ``<world>_ay``, ``<world>_ax``, ``<world>_roll`` are used).
    config : WorldModelParameters
        Its ``trunk``, ``haptic`` and ``filters`` parameter sets (a ``RunConfig``).
    threads : int, optional
        Threads for the four trunk simulations (2 worlds x 2 variants; the integrator releases
        the GIL). Default: the machine's cores, at most 4. Results do not depend on it.

    Returns
    -------
    pa.Table
        Columns :data:`MODEL_COLUMNS`, float64.
    """
    t = session.t
    trunk, haptic, filters = config.trunk, config.haptic, config.filters
    inputs = {
        w: (session.column(f"{w}_ay"), session.column(f"{w}_ax"), session.column(f"{w}_roll"))
        for w in WORLDS
    }
    jobs = [(w, variant) for w in WORLDS for variant in ("extended", "original")]
    n_threads = threads if threads is not None else min(4, os.cpu_count() or 1)

    def run(job: tuple[str, str]) -> Any:
        w, variant = job
        ay, ax, roll = inputs[w]
        return TrunkModel(trunk).simulate(t, ay, ax, roll, variant=variant)

    if n_threads > 1:
        with ThreadPoolExecutor(max_workers=n_threads) as pool:
            sims = dict(zip(jobs, pool.map(run, jobs), strict=True))
    else:
        sims = {job: run(job) for job in jobs}
    cols: dict[str, np.ndarray] = {"t": t}
    perceived: dict[str, np.ndarray] = {}

    def one_world(w: str) -> dict[str, np.ndarray]:
        return world_models(
            t,
            *inputs[w],
            trunk,
            haptic,
            filters,
            trunk_results=(sims[(w, "extended")], sims[(w, "original")]),
        )

    # the worlds' filters are independent (numba and NumPy release the GIL): both cores
    if n_threads > 1:
        with ThreadPoolExecutor(max_workers=min(n_threads, len(WORLDS))) as pool:
            per_world = dict(zip(WORLDS, pool.map(one_world, WORLDS), strict=True))
    else:
        per_world = {w: one_world(w) for w in WORLDS}
    for w in WORLDS:
        out = per_world[w]
        perceived[w] = out.pop("p_lat_perceived")
        cols.update({f"{w}_{k}": v for k, v in out.items()})
    cols["chassis_p_lat_perceived"] = perceived["chassis"]
    cols["cueing_p_lat_perceived"] = perceived["cueing"]
    return pa.table({name: pa.array(cols[name]) for name in MODEL_COLUMNS})
