"""What a scenario will allocate, estimated from its numbers before anything is built.

:func:`check_steps` rejects a step that does not divide its horizon (nothing is silently
rounded); :func:`estimate_bytes` is the memory a :func:`flatsim.simulate.run` of the scenario
needs, checked against :func:`flatsim.schema.memory_limit` by :func:`check_resources` while the
scenario is parsed, so that ``dt = 1e-12`` or ``n_followers = 1e18`` fails in milliseconds with
one line instead of a ``MemoryError`` (or the machine swapping) minutes later.
"""

from __future__ import annotations

from flatsim.schema import check_memory

#: float64 values kept per half step of the horizon: the time grid, the plan's four
#: derivatives of two flat outputs, and temporaries of the plan evaluation (x 6); per
#: open-loop robot the six nominal signals
PER_HALF_STEP = 1 + 6 * 8
PER_HALF_STEP_OPEN_LOOP = 6
#: float64 values per recorded sample and simulated robot: 10 states and 6 outputs, times 3
#: for the per-controller copies, metrics and figures made from them
PER_SAMPLE_ROBOT = 3 * 16
#: float64 values per half step of a delayed leader broadcast, per leader
PER_HALF_STEP_DELAYED = 64
#: float64 values per step of a ``[torque_level]`` run (the leader's history, commands,
#: torques and the plan on the half-step grid), for each of the four runs it makes
PER_TORQUE_STEP = 4 * 64
#: bytes of a run whatever its length (interpreter, NumPy, CasADi, compiled code)
BASE_BYTES = 300e6


def steps(duration: float, dt: float) -> float:
    """``duration / dt`` (a float: it may be far beyond what an int of memory could hold)."""
    return duration / dt


def divides(duration: float, dt: float) -> bool:
    """Whether ``dt`` divides ``duration`` up to float rounding (``1e-9`` relative)."""
    n = duration / dt
    return abs(n - round(n)) <= 1e-9 * max(1.0, n)


def estimate_bytes(duration: float, dt: float, record_every: int, n_followers: int, n_controllers: int,
                   open_loop: bool = False, delayed: bool = False, torque_dt: float | None = None) -> float:
    """Bytes a simulation of this size needs, about (an upper estimate, see the constants).

    Parameters
    ----------
    duration, dt : float
        Horizon and RK4 step, s: ``duration / dt`` steps, twice as many half steps.
    record_every : int
        Steps between recorded samples.
    n_followers, n_controllers : int
        Every compared controller simulates a copy of the team (leader and followers).
    open_loop : bool
        Whether ``open_loop`` is compared (its robots replay nominal signals per half step).
    delayed : bool
        Whether followers receive a delayed leader broadcast (computed per half step).
    torque_dt : float or None
        The ``[torque_level]`` step, when there is one.
    """
    n = steps(duration, dt)
    robots = float(n_followers + 1) * n_controllers
    half = 2 * n + 1
    per_half = PER_HALF_STEP + (PER_HALF_STEP_OPEN_LOOP * (n_followers + 1) if open_loop else 0) \
        + (PER_HALF_STEP_DELAYED if delayed else 0)
    samples = n / record_every + 2
    total = 8 * (half * per_half + samples * robots * PER_SAMPLE_ROBOT)
    if torque_dt is not None:
        total += 8 * PER_TORQUE_STEP * (duration / torque_dt + 1)
    return BASE_BYTES + total


def check_resources(duration: float, dt: float, record_every: int, n_followers: int, n_controllers: int,
                    open_loop: bool, delayed: bool, torque_dt: float | None, override_gb: float | None) -> None:
    """:class:`flatsim.schema.ResourceError` if :func:`estimate_bytes` exceeds the memory limit."""
    need = estimate_bytes(duration, dt, record_every, n_followers, n_controllers, open_loop, delayed, torque_dt)
    check_memory(need, f"scenario: {steps(duration, dt):.3g} steps (duration / dt) x {n_followers + 1} robots x "
                       f"{n_controllers} controllers", override_gb)
