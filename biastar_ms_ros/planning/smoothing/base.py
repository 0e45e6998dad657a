"""The smoother protocol and what every smoother shares: its options, its input, one dense
collision check of a curve and one result builder.

A smoother (:class:`Smoother`) is a class with a ``name`` (the ``SmoothResult.method`` it
reports), the other spellings it accepts (``aliases``), the cap on its control points and a
``smooth(inp)`` method turning the cleaned input (:class:`SmoothInput`: the polyline in
metres, map frame, without duplicates) into a :class:`SmoothResult`.  The registry
(:mod:`.registry`) derives the names from the classes; :func:`~.safe.smooth_safe` cleans the
input, dispatches and samples the path by arc length.

Collision checks: a curve is checked densely (samples at most ``max_spacing_m`` apart, half a
cell) together with the trajectory samples that are handed out (:func:`check_curve`): every
sample with ``is_free`` and, with a chord test (``chords_free``, xy (N, 2) -> bool (N - 1,):
:class:`~biastar_ms_ros.planning.segments.ChordCheck`, exact, when the inflated grid is given),
every chord between consecutive dense samples, so the dense polyline itself is free.
Without the grid the chords are sampled every ``max_spacing_m`` (:func:`sampled_chords`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar, Optional, Protocol

import numpy as np

from ..trajectory import Trajectory
from .backend import QpBackend
from .corridor.options import Corridor, CorridorOptions
from ..budget import Budget
from .min_snap.solve import MIN_SEGMENT_LENGTH_M
from .polynomial import PiecewisePolynomial
from .sample_check import check_trajectory_samples

#: The stage name of a stop during smoothing (``PlanInterrupted.stage``).
STAGE = "smoothing"


@dataclass(frozen=True)
class SmoothingOptions:
    """Settings of :func:`smooth_safe` (units in the names).

    Attributes:
        method: a name of :data:`~.registry.SMOOTHERS` (or an alias, e.g. ``stop_and_turn``).
        max_insertions: minimum snap: total midpoints the repair loop may insert.
        extra_control_points: add 1/4, 1/2, 3/4 points of every segment first (paper).
        solver: minimum snap's QP solver, 'banded' (exact, default), 'osqp' or 'kkt'
            (see :func:`~.min_snap.solve.solve_coefficients`).
        sample_period_s: period of the returned trajectory samples (s).
        max_iterations: maximum re-solves of the repair loop.
        time_allocation, max_time_ratio: see
            :func:`~.min_snap.time_allocation.allocate_segment_times`.
        refine_iterations: re-solves of :func:`~.min_snap.time_allocation.refine_segment_times` per
            minimum snap solve (0 = one global time scale only).
        max_segment_length_m: minimum snap only: split longer polyline segments into equal
            pieces first (metres, ``'auto'`` or None; 'auto' here is at least 4 *
            ``max_spacing_m``, about two cells).  The pieces are on the polyline and are
            part of ``control_points``.
        osqp_settings: OSQP overrides (e.g. ``{'max_iter': 1}`` forces a failure).
        backend: the QP solver backend (None: :func:`~.backend.default_backend`).
        corridor: the ``corridor`` smoother's settings (:class:`~.corridor.options.CorridorOptions`).
        budget: the plan's :class:`~biastar_ms_ros.planning.budget.Budget` (None: none).
            Checked between bounded units of work (every QP solve of the repair loop, of
            the stops and of the corridor, every interior point step and window); every
            OSQP solve is told ``budget.time_left()`` as its time limit
            (:meth:`~.backend.QpBackend.bounded`).  A spent budget, or a solve stopped at
            its limit, raises :class:`~biastar_ms_ros.planning.budget.PlanInterrupted`
            (stage ``smoothing``), never a fallback.
        path_spacing_m: largest arc length between the poses of ``SmoothResult.path``
            (metres; None = 2 * max_spacing_m, one cell).
    """

    method: str = "minimum_snap"
    max_insertions: int = 20
    extra_control_points: bool = False
    solver: str = "banded"
    sample_period_s: float = 0.1
    max_iterations: int = 20
    time_allocation: str = "profile"
    osqp_settings: Optional[dict] = None
    max_time_ratio: Optional[float] = 5.0
    refine_iterations: int = 3
    max_segment_length_m: object = "auto"
    backend: Optional[QpBackend] = None
    corridor: CorridorOptions = CorridorOptions()
    budget: Optional[Budget] = None
    path_spacing_m: Optional[float] = None

    def min_snap_kwargs(self) -> dict:
        """The keyword arguments of :func:`~.min_snap.solve.minimum_snap` these options set
        (besides the solver and the segment length)."""
        return dict(time_allocation=self.time_allocation, max_time_ratio=self.max_time_ratio,
                    osqp_settings=self.osqp_settings, refine_iterations=self.refine_iterations,
                    backend=self.backend, min_segment_length_m=self.merge_eps_m)

    #: set by :func:`smooth_safe` from the collision-check spacing (metres)
    merge_eps_m: float = MIN_SEGMENT_LENGTH_M

    def poll(self) -> None:
        """Raise :class:`~biastar_ms_ros.planning.budget.PlanInterrupted` (stage
        ``smoothing``) when the budget is spent."""
        if self.budget is not None:
            self.budget.check(STAGE)


@dataclass
class SmoothResult:
    """Outcome of :func:`~.safe.smooth_safe` (built by :func:`build_result`).

    Attributes:
        trajectory: sampled trajectory to execute (always present; 0 samples only for
            ``status='invalid_input'``).
        polynomial: the minimum-snap polynomial, or None (Bezier / stop-and-turn / 1 point).
        control_points: (K, 2) control points used (metres) including inserted ones.
        collision_fixes: number of midpoints inserted by the collision loop.
        solver_used: minimum snap's 'banded' | 'osqp' | 'kkt', the corridor's
            (:data:`~.corridor.options.CORRIDOR_SOLVERS`) 'osqp' | 'interior_point' |
            'osqp_windows', or 'none' (no QP: Bezier, stop-and-turn, at rest).
        fallback: None | 'minimum_snap' (the corridor failed, see the message) | 'kkt'
            (the banded solve or OSQP failed, exact KKT used) | 'stops' (the repair loop
            ran out: the robot stops at both ends of the segments that still collided, see
            :func:`~.min_snap.repair.minimum_snap_with_stops`) | 'stop_and_turn'.
        message: human-readable explanation.
        collision_free: every dense sample (spacing <= max_spacing_m) and every sample of
            ``trajectory`` passed ``is_free``.
        method: 'minimum_snap' | 'corridor' | 'bezier' | 'stop_and_turn'.
        status: 'ok' or 'invalid_input'.
        iterations: QP solves performed (the collision loop's, or the corridor's).
        corridor: the boxes of the ``corridor`` smoother (None for the others).
        path: (P, 2) the geometric path of ``trajectory`` sampled by ARC LENGTH (metres):
            consecutive poses at most ``path_spacing_m`` apart along the curve, every
            chord between them checked free (see :func:`arc_length_path`); None when
            ``status='invalid_input'``.
        path_times_s: (P,) seconds: when the trajectory passes each point of ``path``.
    """

    trajectory: Trajectory
    polynomial: Optional[PiecewisePolynomial]
    control_points: np.ndarray
    collision_fixes: int
    solver_used: str
    fallback: Optional[str]
    message: str
    collision_free: bool
    method: str = "minimum_snap"
    status: str = "ok"
    iterations: int = 0
    corridor: Optional[Corridor] = None
    path: Optional[np.ndarray] = None
    path_times_s: Optional[np.ndarray] = None


def empty_trajectory() -> Trajectory:
    """A trajectory of 0 samples (the result of invalid input)."""
    z = np.zeros(0)
    return Trajectory(z, z, z, z, z, z, z, z, z, z)


def all_free(is_free: Callable[[np.ndarray], np.ndarray], xy: np.ndarray) -> np.ndarray:
    """``is_free`` of points ``xy`` (N, 2) metres as a bool (N,) array."""
    return np.asarray(is_free(np.asarray(xy, dtype=float).reshape(-1, 2)), dtype=bool).reshape(-1)


#: A chord test: ``f(xy (N, 2) metres) -> bool (N - 1,)``, True where the chord from point i
#: to point i + 1 touches no blocked cell.
ChordsFree = Callable[[np.ndarray], np.ndarray]


def sampled_chords(is_free: Callable[[np.ndarray], np.ndarray], spacing_m: float) -> ChordsFree:
    """The chord test without a grid: every chord sampled (its ends included) at most
    ``spacing_m`` apart and each sample tested with ``is_free`` (not exact: a chord may cut
    a blocked cell's corner between two samples; the planner passes the grid, and
    :class:`~biastar_ms_ros.planning.segments.ChordCheck` is exact)."""
    spacing = float(spacing_m)

    def chords(xy: np.ndarray) -> np.ndarray:
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        if pts.shape[0] < 2:
            return np.zeros(0, dtype=bool)
        lengths = np.hypot(*np.diff(pts, axis=0).T)
        with np.errstate(invalid="ignore", over="ignore"):
            pieces = np.ceil(lengths / spacing)
        if not np.isfinite(pieces).all():
            return np.zeros(pts.shape[0] - 1, dtype=bool)
        n = np.maximum(pieces.astype(np.int64), 1) + 1  # samples per chord, both ends
        owner = np.repeat(np.arange(n.size), n)
        first = np.concatenate(([0], np.cumsum(n)[:-1]))
        frac = (np.arange(owner.size) - first[owner]) / (n[owner] - 1)
        samples = pts[owner] + frac[:, None] * (pts[owner + 1] - pts[owner])
        return np.logical_and.reduceat(all_free(is_free, samples), first)

    return chords


def samples_free(is_free: Callable[[np.ndarray], np.ndarray], chords_free: Optional[ChordsFree],
                 xy: np.ndarray) -> np.ndarray:
    """bool (N,): sample i of the polyline ``xy`` (N, 2) metres passes ``is_free`` and, with
    ``chords_free``, both chords at it (to i - 1 and i + 1) are free: a blocked chord marks
    both of its ends."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    free = all_free(is_free, pts)
    if chords_free is not None and pts.shape[0] >= 2:
        chord = np.asarray(chords_free(pts), dtype=bool).reshape(-1)
        free[:-1] &= chord
        free[1:] &= chord
    return free


@dataclass(frozen=True)
class CurveCheck:
    """The dense collision check of a curve (:func:`check_curve`).

    Attributes:
        free: (N,) True where a sample is free: the dense samples first, then the
            trajectory's.
        segments: (N,) the segment (piece) of every sample, or None when not given.
        positions: (M, 2) metres, the positions of every trajectory sample when they were
            all computed (:meth:`SmoothInput.check_polynomial` on a curve whose dense
            samples pass), else None.
        bad: the sorted blocked segments when the check found them itself
            (:meth:`SmoothInput.check_polynomial`'s compiled check on the inflated grid:
            then ``free`` and ``segments`` are the dense samples' only, and with ``first``
            it may hold only the first blocked segments, see there), else None.
    """

    free: np.ndarray
    segments: Optional[np.ndarray] = None
    positions: Optional[np.ndarray] = None
    bad: Optional[np.ndarray] = None

    @property
    def ok(self) -> bool:
        """Every sample free."""
        if self.bad is not None:
            return bool(self.bad.size == 0)
        return bool(self.free.all())

    @property
    def blocked(self) -> int:
        """The number of samples in blocked cells."""
        return int(np.count_nonzero(~self.free))

    @property
    def size(self) -> int:
        """The number of samples checked."""
        return int(self.free.shape[0])

    def blocked_segments(self) -> np.ndarray:
        """The sorted unique segments with a blocked sample (needs ``segments``, indices
        >= 0): ``np.unique`` of them, by counting (linear in the samples and segments)."""
        if self.bad is not None:
            return self.bad
        hit = np.asarray(self.segments)[~self.free]
        return np.flatnonzero(np.bincount(hit)) if hit.size else hit.astype(np.int64)


def check_curve(is_free: Callable[[np.ndarray], np.ndarray], dense_xy: np.ndarray,
                trajectory: "Trajectory | np.ndarray", dense_segments: Optional[np.ndarray] = None,
                trajectory_segments: Optional[np.ndarray] = None,
                chords_free: Optional[ChordsFree] = None) -> CurveCheck:
    """THE collision check of a smoothed curve: its dense samples ``dense_xy`` (N, 2) metres
    (spacing at most ``max_spacing_m``, e.g. from a Bernstein speed bound, in order along the
    curve) and the samples of the ``trajectory`` handed out (a :class:`Trajectory`, or its
    positions (M, 2) metres), each set in one ``is_free`` query (a point test); with
    ``chords_free``, the chords between consecutive dense samples too (a blocked chord
    marks the samples at both its ends, :func:`samples_free`).  With both segment arrays
    (the piece of every sample) the result can name the colliding segments."""
    traj_xy = (trajectory.positions() if isinstance(trajectory, Trajectory)
               else np.asarray(trajectory, dtype=float).reshape(-1, 2))
    free = np.concatenate((all_free(is_free, dense_xy), all_free(is_free, traj_xy)))
    n = len(dense_xy)
    if chords_free is not None and n >= 2:
        chord = np.asarray(chords_free(np.asarray(dense_xy, dtype=float)), dtype=bool).reshape(-1)
        free[:n - 1] &= chord
        free[1:n] &= chord
    seg = None
    if dense_segments is not None and trajectory_segments is not None:
        seg = np.concatenate((dense_segments, trajectory_segments))
    return CurveCheck(free=free, segments=seg)


def build_result(method: str, trajectory: Trajectory, control_points: np.ndarray, message: str,
                 *, collision_free: bool, polynomial: Optional[PiecewisePolynomial] = None,
                 solver_used: str = "none", fallback: Optional[str] = None,
                 collision_fixes: int = 0, iterations: int = 0, status: str = "ok",
                 corridor: Optional[Corridor] = None, path: Optional[np.ndarray] = None,
                 path_times_s: Optional[np.ndarray] = None) -> SmoothResult:
    """THE builder of a :class:`SmoothResult` (every smoother and the dispatch use it)."""
    return SmoothResult(trajectory=trajectory, polynomial=polynomial,
                        control_points=control_points, collision_fixes=int(collision_fixes),
                        solver_used=solver_used, fallback=fallback, message=message,
                        collision_free=bool(collision_free), method=method, status=status,
                        iterations=int(iterations), corridor=corridor, path=path,
                        path_times_s=path_times_s)


def invalid_result(method: str, message: str) -> SmoothResult:
    """``status='invalid_input'``: no trajectory (0 samples), no path."""
    return build_result(method, empty_trajectory(), np.zeros((0, 2)), message,
                        collision_free=False, status="invalid_input")


@dataclass
class SmoothInput:
    """The cleaned input every smoother receives (built by :func:`~.safe.smooth_safe`)."""

    pts: np.ndarray  # (K, 2) polyline without duplicates (metres, map frame)
    ctrl: np.ndarray  # control points (with the extra quarter points if asked)
    limits: object  # the kinematic Limits (validated)
    is_free: Callable[[np.ndarray], np.ndarray]
    max_spacing_m: float
    options: SmoothingOptions
    method: str
    polyline_free: bool
    poly_note: str
    inflated: object = None  # the InflatedGrid (the corridor smoother needs it)
    #: the chord test (exact on ``inflated`` when given, else :func:`sampled_chords`)
    chords_free: Optional[ChordsFree] = None

    def result(self, trajectory: Trajectory, control_points: np.ndarray, message: str,
               **fields) -> SmoothResult:
        """:func:`build_result` for this input: its method, ``poly_note`` appended to the
        message (the warning when the input polyline itself is not free)."""
        return build_result(self.method, trajectory, control_points, message + self.poly_note,
                            **fields)

    def check(self, dense_xy: np.ndarray, trajectory: "Trajectory | np.ndarray",
              dense_segments: Optional[np.ndarray] = None,
              trajectory_segments: Optional[np.ndarray] = None) -> CurveCheck:
        """:func:`check_curve` with this input's ``is_free`` and chord test."""
        return check_curve(self.is_free, dense_xy, trajectory, dense_segments,
                           trajectory_segments, self.chords_free)

    def check_polynomial(self, poly: PiecewisePolynomial, dense_xy: np.ndarray,
                         dense_segments: np.ndarray, sample_period_s: float,
                         first: Optional[int] = None) -> CurveCheck:
        """:meth:`check` of ``poly``: its dense samples ``dense_xy`` (N, 2) metres with their
        segments (N,), and the trajectory samples every ``sample_period_s`` seconds
        (:meth:`~.polynomial.PiecewisePolynomial.sample_positions_located`), with the same
        verdict and the same :meth:`CurveCheck.blocked_segments`: the dense samples first;
        when one is blocked, the trajectory samples of the segments already rejected are
        not evaluated (they cannot change the set), and ``positions`` is None; else every
        trajectory sample is checked and ``positions`` holds them (for
        :meth:`~.polynomial.PiecewisePolynomial.sample_located`) when all are free.

        ``first`` (>= 1, or None for all): only the first ``first`` blocked segments are
        needed (the repair loop inserts at most that many midpoints): then
        ``blocked_segments()[:first]`` is the full check's ``[:first]`` (and ``ok`` the
        same), the rest may be missing.  On the inflated grid (``is_free`` is
        ``inflated.points_free``) the trajectory samples are checked in one compiled pass
        (:func:`~.sample_check.check_trajectory_samples`: the same positions and cells,
        the rest of a segment's samples left out after its first blocked one, the
        segments after the first ``first`` blocked ones too); ``bad`` holds the result."""
        dense_free = samples_free(self.is_free, self.chords_free, dense_xy)
        if self.inflated is not None and self.is_free == self.inflated.points_free:
            skip = np.zeros(poly.num_segments, dtype=bool)
            skip[np.asarray(dense_segments)[~dense_free]] = True
            keep = not skip.any()
            res = check_trajectory_samples(poly, sample_period_s, self.inflated, skip,
                                           need=0 if first is None else max(1, int(first)),
                                           keep=keep)
            return CurveCheck(free=dense_free, segments=dense_segments,
                              positions=res.positions, bad=np.flatnonzero(res.bad | skip))
        positions = None
        if dense_free.all():
            traj_xy, traj_seg = poly.sample_positions_located(sample_period_s)
            positions = traj_xy
        else:
            skip = np.zeros(poly.num_segments, dtype=bool)
            skip[np.asarray(dense_segments)[~dense_free]] = True
            traj_xy, traj_seg = poly.sample_positions_located(sample_period_s, skip=skip)
        free = np.concatenate((dense_free, all_free(self.is_free, traj_xy)))
        return CurveCheck(free=free, segments=np.concatenate((dense_segments, traj_seg)),
                          positions=positions)


class Smoother(Protocol):
    """A smoother of the registry (:mod:`.registry`).

    Attributes:
        name: the method it reports (``SmoothResult.method``) and the registry key.
        aliases: other spellings :func:`~.safe.smooth_safe` accepts for it.
        listed_name: the spelling in :data:`~.registry.SMOOTHERS` (the planner's, CLI's and
            node's choices); usually ``name``.
        max_control_points: most control points it takes in one plan (None: no cap).
    """

    name: ClassVar[str]
    aliases: ClassVar[tuple[str, ...]]
    listed_name: ClassVar[str]
    max_control_points: ClassVar[Optional[int]]

    def smooth(self, inp: SmoothInput) -> SmoothResult:
        """The trajectory of ``inp`` (never raises for bad geometry; a plan's stop raises)."""
        ...
