"""Estimator parameters: one immutable object, named presets, YAML overrides."""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Literal

from .._errors import InputError, ParameterError
from .._validation import as_number, read_yaml

__all__ = ["Params", "PRESETS"]

Distance = Literal["paper", "approach", "sight", "euclidean", "line", "geodesic", "field"]
Emission = Literal["paper", "rational"]
_DISTANCES = ("paper", "approach", "sight", "euclidean", "line", "geodesic", "field")


@dataclass(frozen=True)
class Params:
    """Everything that shapes the estimator. Immutable: derive variants with :meth:`replace`.

    Parameters
    ----------
    name : str
        Preset name this set derives from (for reports).
    sigma : float
        Standard deviation of the association Gaussian, metres. The paper's
        σ² = 0.005 (σ ≈ 0.071 m) is the ``paper`` preset's value.
    distance : {'field', 'paper', 'approach', 'sight', 'euclidean', 'line', 'geodesic'}
        Distance from a pose to each goal. 'field' (the default): the walking distance,
        read from a distance field per goal solved once on the floorplan by fast
        marching (a straight line on open floor, the shortest way round obstacles),
        except where robots block a way and lengthen the way through the Voronoi nodes
        in sight: there the distance is that way, straight to a node and then its walking
        distance with the walk round the robots from it (``PathDistances.walking_detour``;
        ``inf`` when they cut the goal off); plus the way round a robot disc that stands on
        the straight line to a goal in sight.
        The others modulate Voronoi path distances: 'paper' ``c·F`` (the paper's
        association-weighted path distance); 'approach'
        ``Σ c_i (|p − n_i| + F_ij)``, adding the way to each node; 'sight' as
        'approach' but the straight distance where the goal is in sight (not hidden
        by a wall or a robot disc); 'euclidean' the straight distance always (the
        paper's HMM on straight-line distances, a baseline); 'line' the straight
        distance plus the detour robots force, measured on the graph
        (``Σ c_i (F_ij − F⁰_ij)`` with F⁰ the distances without robots; ``inf`` when
        robots cut the goal off); 'geodesic' as 'sight', with the walking
        distance from each node (straight between nodes in sight of each other, see
        ``VoronoiGraph.goal_geodesic``) in place of the Voronoi path, plus the
        robots' detour as in 'line'.
    emission : {'rational', 'paper'}
        How a move becomes evidence. 'paper': the normalised motion validation v in
        [0, 1] per goal, low-pass filtered, with the paper's emission
        ``[tanh(v), tanh(1 − Δ), 0]`` or the irrational row when φ ≤ threshold.
        'rational' (the default): a walker heading for goal j steps in a direction
        whose progress towards j, ``p_j = (D_j(l') − D_j(l)) / r`` per metre of the
        step (1 straight at the goal, −1 straight away), follows a von Mises law of
        concentration κ over the possible moves (the alternatives on the circle, so
        walls and cut-off goals are accounted for); a random (irrational) walker picks
        a direction uniformly. A goal that robots cut off from the worker and from every
        alternative move can be walked towards only the usual way, up to the robots: a move
        away from it on that way (the walking distance without robots) counts against it as
        on open floor, a move towards it is no evidence for it; a move into where it is cut
        off, while other moves keep it, counts as the worst move. Goal j's emission is the likelihood
        ratio of the real move, ``x_j = κ p_j − log mean_a exp(κ p_aj)``, made robust to steps that aim
        elsewhere for a moment (a colleague, a rack face, the middle of an aisle rather
        than the taut way round its corner) as ``log((1 − ε) e^x_j + ε)`` with ε the
        ``distraction``, and scaled by ``r / evidence_length``:
        evidence grows with metres walked, the same at any update rate, and a worker
        standing still (swaying) gives none. Irrational emits 1, and unknown the
        mixture (the mean of the likelihood ratios) of the two best goals (the walker
        heads for one of them, undecided which; with one goal, of it and irrational).
        Arrival: within ``arrival_radius`` walking metres of a goal and not walking away
        from it, goal j's emission gains ``arrival_rate`` nats per second.
    concentration : float
        κ of the 'rational' emission: how tightly a walker's direction follows the
        shortest way to its goal (κ = 4 is about ±30°).
    distraction : float
        ε of the 'rational' emission, in [0, 1): the share of steps of a goal-directed
        walker that are not aimed at its goal (they count as a random step), so no single
        step can speak strongly against a goal.
    persistence : float
        κ_p of the 'rational' emission: how strongly a walker keeps its direction from one
        move to the next. A goal-directed walker picks a move ``∝ exp(κ p_j + κ_p cos τ)``,
        τ the turn from its last move, so it turns towards its goal over a few moves rather
        than at once (a von Mises round a direction between the two), and the wandering
        walker of *irrational* keeps its direction in the same way; 0: the walker's
        direction depends on its goal alone, and the wanderer's is random. Per update move
        (at least ``min_step`` while walking); a worker who stood still walks on in any
        direction. Default 2, with ``reorientation`` 0.5 (``benchmarks/eval/selection.md``,
        25 Dec, fourth session).
    reorientation : float
        With ``persistence``: the share of moves in which a walker, goal-directed or
        wandering alike, picks its direction anew, without regard to its last move (a
        correlated random walk with reorientations): a move is the mixture
        ``(1 − ρ) · persistent + ρ · memoryless``. 0: every move keeps the direction; a
        wanderer then never turns back, and a turn back reads as heading for the goal
        behind (a random walk in a ring of aisles read *unknown*, not *irrational*). No
        effect without ``persistence``. Default 0.5.
    evidence_length : float
        Metres walked per independent direction sample in the 'rational' emission: a
        walk of this length in the best direction gives ``κ − log I0(κ)`` nats.
    arrival_radius : float
        Metres (walking distance) within which a worker who stops or keeps approaching
        is taken to be arriving at that goal ('rational' emission).
    arrival_rate : float
        Evidence for the goal being arrived at, nats per second ('rational' emission).
    body_radius : float
        Metres a walker's centre keeps from walls in the walking distance ('field'): the
        walk is solved for the centre, so a gap narrower than twice this (or a hole in a
        drawn wall, a SLAM map's speckle) is no way through, and the way round a corner
        keeps this from it (``aislemind.graph.walking_distance_field``; on cells smaller
        than 2r: a map of 0.4 m cells keeps a hole a cell wide open). 0.2 (the default):
        a gap under 0.4 m, the floor filter's ``min_width``, is closed; a point walker (0)
        takes a hole a cell wide in a wall for a door, and a worker walking to the real door
        reads as walking away from the goal beyond. On the training data the radii 0, 0.1,
        0.2 and 0.25 are level (0.2 highest by a hair; ``benchmarks/eval/selection.md``,
        18 Dec, second session).
    worker_width : float or None
        A robot cuts a way of the graph only where the free width it leaves beside its
        disc is narrower than this, metres; elsewhere the worker walks round it. None:
        the paper's rule (every edge that meets a disc is cut).
    wide_berth : float or None
        A second, cautious way round the robots ('field' distance, 'rational' emission): a
        worker who keeps this much free width beside a robot, metres, and takes the long
        way where less is left (a robot carrying a rack is no thing to squeeze past). Where
        the two ways cut different edges, each goal's evidence is the average of the move's
        likelihood on either way, weighted by how well each has fitted the walk so far (the
        route is a choice the worker keeps, forgotten at ``alpha`` as the goal states are);
        where they cut the same edges nothing changes. Used only when wider than
        ``worker_width`` (with ``worker_width`` None every edge a disc meets is cut already).
        None (the default): one way, ``worker_width``'s. 1.5 took one of the two false alarms
        of the twin's training legs away and changed nothing on the JuPedSim training walks,
        whose agents squeeze past; held out it changed nothing distinguishable, and it cost
        the live service 40 % of its workers (``benchmarks/eval/selection.md``, 18 Dec; measured
        before a goal closed all round by robots stopped counting as the worst move).
    use_heading : bool
        Weigh nodes by the paper's triangular heading function Φ.
    node_spacing : float or None
        Waypoint spacing used when aislemind builds the graph for this estimator, metres.
    robot_radius : float
        Robot disc radius, metres.
    min_step : float or None
        Update when the worker has moved at least this far since the last update, metres
        (or turned, see ``trigger_turn``, or ``max_interval`` passed). A step shorter than
        a tracker's noise carries no direction, and the rational emission weighs evidence
        by metres walked, so fewer, longer steps say the same. Where no heading is given,
        the direction of motion is measured over at least this far too (a worker standing
        with a few cm of tracker noise would otherwise turn at every pose). None: the
        paper's trigger, update whenever the worker's grid cell changed (and the direction
        of motion since the last pose).
    trigger_turn : float
        Update when the heading turned more than this since the last update, radians
        (or when the worker's grid cell changed).
    max_interval : float or None
        Also update when this many seconds passed since the last update, even if the
        worker stayed in the same cell: a worker standing at a goal keeps giving
        evidence of arrival, and the estimate stays fresh. None: the paper's trigger only.
    n_positions, n_headings : int
        Alternative moves: points on the circle around the previous position, and
        headings at each (the paper's 16 and 8).
    rates : {'update', 'second'}
        Units of ``alpha``–``delta``: probabilities per update (the paper), or rates
        per second, converted for each update as ``1 − exp(−rate · dt)``.
    alpha, beta, gamma, delta : float
        Goal → unknown; unknown → each goal; unknown → irrational; irrational → unknown.
    lowpass : float
        Used by the 'paper' emission only.
        First-order low-pass filter on v. With ``rates='update'`` the smoothing
        coefficient per update in (0, 1] (1 = no filtering); with ``rates='second'``
        a time constant in seconds (0 = no filtering).
    irrational_window : float
        Used by the 'paper' emission only.
        φ averages the filtered v over this many seconds of updates (the paper's m:
        irrational after about 1 s of approaching no goal).
    irrational_threshold : float
        Used by the 'paper' emission only.
        φ above it: goal-directed emission; at or below: irrational emission.
    evidence_step : float or None
        Used by the 'paper' emission only.
        Metres walked that carry one full update's worth of evidence: the emission
        of an update is raised to the power ``min(1, moved / evidence_step)``, so a
        worker standing or turning on the spot gives little evidence and the model
        behaves the same at any sensor rate. None: every update counts fully (paper).
    evidence_gain : float
        Used by the 'paper' emission only.
        Exponent on each update's emission row (after ``evidence_step``): 1 is the
        paper's emission; above 1 sharpens the tanh(v) likelihood, which spans only
        [0, 0.76].
    inference : {'viterbi', 'forward'}
        Online Viterbi (the paper) or forward filtering (sum-product).
    emission_floor : float
        Smallest emission probability, so that no state's belief becomes exactly 0
        and the filter can always recover.
    max_candidates : int
        Nodes considered for association: the nearest this many to the worker.
    pose_tolerance : float
        The localisation error a pose may have, metres: a pose inside an obstacle is
        moved to the nearest free cell when that is at most this far (farther, the pose
        is skipped), and a move is a jump (``max_speed``) only beyond this much more.
    max_speed : float
        A pose that implies a faster move since the last update, m/s, by more than
        ``pose_tolerance`` (a tracker's noise) is a tracking jump: it becomes the new
        reference without validating the move.
    max_gap : float or None
        A pose more than this many seconds after the one before (the tracker lost the
        worker meanwhile) becomes the new reference without validating the move: the way
        walked in between is not known, and taken as one straight move it counted as
        metres of evidence (a 60 s gap and 8 m later: 0.13 m/s, no jump). The belief is
        kept as it was. None: no limit.
    """

    name: str = "default"
    sigma: float = 0.5
    distance: Distance = "field"
    emission: Emission = "rational"
    concentration: float = 2.0
    evidence_length: float = 0.25
    persistence: float = 2.0
    reorientation: float = 0.5
    distraction: float = 0.2
    arrival_radius: float = 1.0
    arrival_rate: float = 3.0
    body_radius: float = 0.2
    worker_width: float | None = 0.6
    wide_berth: float | None = None
    use_heading: bool = True
    node_spacing: float | None = 1.0
    robot_radius: float = 1.0
    min_step: float | None = 0.2
    trigger_turn: float = math.pi / 8
    max_interval: float | None = 0.5
    n_positions: int = 16
    n_headings: int = 8
    rates: Literal["update", "second"] = "second"
    alpha: float = 0.8
    beta: float = 0.2
    gamma: float = 0.1
    delta: float = 2.0
    lowpass: float = 0.2
    irrational_window: float = 1.0
    irrational_threshold: float = 0.5
    evidence_step: float | None = 0.1
    evidence_gain: float = 1.0
    inference: Literal["viterbi", "forward"] = "viterbi"
    emission_floor: float = 1e-9
    max_candidates: int = 24
    pose_tolerance: float = 0.5
    max_speed: float = 4.0
    max_gap: float | None = 5.0

    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ParameterError(f"parameter {what}")

        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ParameterError(f"parameter '{f.name}' must be finite (got {v})")
        need(isinstance(self.use_heading, bool), f"'use_heading' must be true or false (got {self.use_heading!r})")
        for name in ("n_positions", "n_headings", "max_candidates"):
            v = getattr(self, name)
            need(isinstance(v, int) and not isinstance(v, bool), f"'{name}' must be a whole number (got {v!r})")
        need(self.sigma > 0, f"'sigma' must be positive metres (got {self.sigma})")
        need(self.distance in _DISTANCES, f"'distance' must be one of {', '.join(_DISTANCES)} (got {self.distance!r})")
        need(self.emission in ("paper", "rational"), f"'emission' must be 'paper' or 'rational' (got {self.emission!r})")
        need(self.concentration > 0, f"'concentration' must be positive (got {self.concentration})")
        need(self.persistence >= 0, f"'persistence' must be >= 0 (got {self.persistence})")
        need(0 <= self.reorientation <= 1, f"'reorientation' must be in [0, 1] (got {self.reorientation})")
        need(0 <= self.distraction < 1, f"'distraction' must be in [0, 1) (got {self.distraction})")
        need(self.evidence_length > 0, f"'evidence_length' must be positive metres (got {self.evidence_length})")
        need(self.arrival_radius >= 0, f"'arrival_radius' must be >= 0 metres (got {self.arrival_radius})")
        need(self.arrival_rate >= 0, f"'arrival_rate' must be >= 0 nats per second (got {self.arrival_rate})")
        need(self.max_interval is None or self.max_interval > 0, f"'max_interval' must be positive seconds or null (got {self.max_interval})")
        need(0 <= self.body_radius <= 1, f"'body_radius' must be 0 to 1 metre, a person's half-width (got {self.body_radius})")
        need(self.worker_width is None or self.worker_width >= 0, f"'worker_width' must be >= 0 metres or null (got {self.worker_width})")
        need(self.wide_berth is None or self.wide_berth >= 0, f"'wide_berth' must be >= 0 metres or null (got {self.wide_berth})")
        need(self.node_spacing is None or self.node_spacing > 0, f"'node_spacing' must be positive or null (got {self.node_spacing})")
        need(self.robot_radius >= 0, f"'robot_radius' must be >= 0 metres (got {self.robot_radius})")
        need(self.min_step is None or self.min_step > 0, f"'min_step' must be positive metres or null (got {self.min_step})")
        need(0 <= self.trigger_turn <= math.pi, f"'trigger_turn' must be in [0, pi] radians (got {self.trigger_turn})")
        need(self.n_positions >= 2, f"'n_positions' must be at least 2 (got {self.n_positions})")
        need(self.n_headings >= 1, f"'n_headings' must be at least 1 (got {self.n_headings})")
        need(self.rates in ("update", "second"), f"'rates' must be 'update' or 'second' (got {self.rates!r})")
        for name in ("alpha", "beta", "gamma", "delta"):
            v = getattr(self, name)
            if self.rates == "update":
                need(0 < v < 1, f"'{name}' must be a probability in (0, 1) per update (got {v})")
            else:
                need(v > 0, f"'{name}' must be a positive rate per second (got {v})")
        if self.rates == "update":
            need(0 < self.lowpass <= 1, f"'lowpass' must be a coefficient in (0, 1] per update (got {self.lowpass})")
            need(self.beta + self.gamma < 1, "'beta' + 'gamma' must be below 1")
        else:
            need(self.lowpass >= 0, f"'lowpass' must be a time constant >= 0 seconds (got {self.lowpass})")
        need(self.irrational_window >= 0, f"'irrational_window' must be >= 0 seconds (got {self.irrational_window})")
        need(0 <= self.irrational_threshold < 1, f"'irrational_threshold' must be in [0, 1) (got {self.irrational_threshold})")
        need(self.evidence_step is None or self.evidence_step > 0, f"'evidence_step' must be positive or null (got {self.evidence_step})")
        need(self.evidence_gain > 0, f"'evidence_gain' must be positive (got {self.evidence_gain})")
        need(self.inference in ("viterbi", "forward"), f"'inference' must be 'viterbi' or 'forward' (got {self.inference!r})")
        need(0 <= self.emission_floor < 0.01, f"'emission_floor' must be in [0, 0.01) (got {self.emission_floor})")
        need(self.max_candidates >= 1, f"'max_candidates' must be at least 1 (got {self.max_candidates})")
        need(self.max_speed > 0, f"'max_speed' must be positive m/s (got {self.max_speed})")
        need(self.max_gap is None or self.max_gap > 0, f"'max_gap' must be positive seconds or null (got {self.max_gap})")
        need(self.pose_tolerance >= 0, f"'pose_tolerance' must be >= 0 metres (got {self.pose_tolerance})")

    # -- derived ---------------------------------------------------------------
    def per_update(self, dt: float, n_goals: int = 1) -> tuple[float, float, float, float]:
        """α, β, γ, δ as probabilities for an update ``dt`` seconds after the last one.

        With per-second rates, a state with leaving rate λ leaves within dt with
        probability ``1 − exp(−λ dt)``. The unknown state has competing exits (to each
        of ``n_goals`` goals at β, to irrational at γ): it leaves with total rate
        ``Λ = gβ + γ`` and the exit is split in proportion, so ``1 − gβ − γ`` stays
        positive for any gap ``dt``.
        """
        if self.rates == "update":
            return self.alpha, self.beta, self.gamma, self.delta
        dt = max(dt, 0.0)
        total = n_goals * self.beta + self.gamma
        leave = -math.expm1(-total * dt)
        return (
            -math.expm1(-self.alpha * dt),
            leave * self.beta / total,
            leave * self.gamma / total,
            -math.expm1(-self.delta * dt),
        )

    @property
    def max_goals(self) -> int:
        """g_max = ⌊(1 − γ)/β⌋ (for per-second rates, at the 10 Hz reference rate)."""
        if self.rates == "update":
            b, c = self.beta, self.gamma
        else:  # the paper's bound for the per-update probabilities at the 10 Hz reference rate
            b, c = -math.expm1(-self.beta * 0.1), -math.expm1(-self.gamma * 0.1)
        return int(math.floor((1.0 - c) / b + 1e-9))

    def smoothing(self, dt: float) -> float:
        """Low-pass coefficient for an update ``dt`` seconds after the last one."""
        if self.rates == "update":
            return self.lowpass
        if self.lowpass == 0:
            return 1.0
        return -math.expm1(-max(dt, 0.0) / self.lowpass)

    # -- construction ------------------------------------------------------------
    def __new__(cls, *args: Any, **kwargs: Any) -> Params:
        # ``Params(foo=1)``: the parameter named, as replace() and a --params file say it (the
        # dataclass's own TypeError named no known key)
        unknown = set(kwargs) - {f.name for f in fields(cls)}
        if unknown:
            raise ParameterError(f"unknown parameter {sorted(unknown)[0]!r} (known: {', '.join(f.name for f in fields(cls))})")
        return super().__new__(cls)

    def replace(self, **changes: Any) -> Params:
        """A copy with some fields changed (validated; an unknown name is refused by ``__new__``)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def preset(cls, name: str) -> Params:
        """A named preset: 'default', 'paper', 'paper-euclidean' or 'geodesic' (see :data:`PRESETS`)."""
        try:
            return PRESETS[name]
        except KeyError:
            raise ParameterError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})") from None

    @classmethod
    def from_yaml(cls, path: str | Path, base: Params | None = None) -> Params:
        """Read overrides from YAML. ``preset: NAME`` picks the base; other keys override it."""
        doc = read_yaml(path, InputError)
        if doc is None:
            doc = {}
        if not isinstance(doc, dict):
            raise InputError(f"{path}: a parameters file must be a mapping of names to values")
        doc = dict(doc)
        try:
            p = cls.preset(str(doc.pop("preset"))) if "preset" in doc else (base or PRESETS["default"])
            numbers = _float_fields()
            for k, v in doc.items():
                if k not in numbers:
                    continue
                if isinstance(v, int) and not isinstance(v, bool):
                    doc[k] = float(v)  # YAML reads 2 as an int
                elif isinstance(v, str) and as_number(v) is not None:
                    doc[k] = as_number(v)  # YAML 1.1 reads 5e-1 (no dot) as text
                elif not (isinstance(v, float) or (v is None and numbers[k])):
                    raise ParameterError(f"parameter '{k}' must be a number (got {v!r})")
            return p.replace(**doc)
        except ParameterError as exc:
            raise InputError(f"{path}: {exc}") from None
        except TypeError as exc:
            raise InputError(f"{path}: {exc}") from None


def _float_fields() -> dict[str, bool]:
    """Params fields holding a float: name -> whether None is allowed too."""
    hints = typing.get_type_hints(Params)
    out = {}
    for f in fields(Params):
        t = hints[f.name]
        if t is float or float in typing.get_args(t):
            out[f.name] = type(None) in typing.get_args(t)
    return out


PRESETS: dict[str, Params] = {
    # Our default: see README "Choosing the default" for the measurements behind each value.
    "default": Params(),
    # The paper's model as written (association, path distance, motion validation, tanh
    # emission, its transition matrix and online Viterbi), plus numerical safety only.
    # The low-pass coefficient and the window are not given numerically in the paper:
    # 0.5 per update and 1 s are our reading.
    "paper": Params(
        name="paper",
        sigma=math.sqrt(0.005),
        distance="paper",
        emission="paper",
        worker_width=None,
        max_interval=None,
        min_step=None,
        node_spacing=None,
        rates="update",
        alpha=0.5,
        beta=0.1,
        gamma=0.05,
        delta=0.1,
        lowpass=0.5,
        irrational_window=1.0,
        evidence_step=None,
        body_radius=0.0,  # not read by its distance; kept as it was, so recorded parameters stay the paper's
        persistence=0.0,  # (nor these, by its emission)
        reorientation=0.0,
    ),
}
PRESETS["paper-euclidean"] = dataclasses.replace(PRESETS["paper"], name="paper-euclidean", distance="euclidean")
# The default of aislemind 0.1 (Voronoi walking distances, the paper's emission, robots
# cutting every edge they touch), kept so that its figures can be reproduced.
PRESETS["geodesic"] = Params(
    name="geodesic", distance="geodesic", emission="paper", worker_width=None, max_interval=None, min_step=None,
    alpha=1.6, beta=0.2, gamma=0.3, delta=1.05, body_radius=0.0, persistence=0.0, reorientation=0.0,
)
