"""The Tracker: one step of reference correction, monitoring and relearning per setpoint period.

Pure: no asyncio, no I/O, no clock. The flight process and the evaluator drive the same object
through one step driver (companion/tracker/driver.py: observe, relearn, command):
  observe(t, p, v)   the state at step k arrives: record the sample of step k-1, the observed
                     deviation d(k), the validity s(k) of the last prediction; True = relearn due
  command()          the setpoint r(k+1), r_v(k+1) to send now, with everything the log needs
  relearn_job() / install(model)   relearning, in line (evaluator) or in the relearn process (flight)

Phases: collecting (a model is waiting for its first K samples; the paper flies uncorrected,
`best` flies the non-learned rule meanwhile), correcting. Time t is in seconds from the start
of the trajectory.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from companion.config import Method, Monitor, TrackerConfig
from companion.learning.features import StepInputs
from companion.learning.model import Model
from companion.tracker.history import History
from companion.tracker.laws import across, clamp_norm, lookahead_step, pid
from companion.tracker.predictor import ModelPredictor, Now, Predictor
from companion.tracker.relearn import Relearned, RelearnJob
from companion.trajectory import Trajectory

Array = npt.NDArray[np.float64]
NAN3 = np.full(3, np.nan)
MAX_GAP_STEPS = 5  # the velocity filter starts again after a gap in the states this long
MAX_LAG_STEPS = 10  # a state older than this many steps is used as if it were that old
AGE_WINDOW_STEPS = 20  # the age is the median of the last this many (1 s at 20 Hz)
# a state whose own age is further than this from the median is off the grid: a telemetry stall
# (the same state again, older each step) or a burst after it; nearer, it is moved onto the grid
OFF_GRID_STEPS = 1.0
# the product guard hands the correction back to the model only once its replayed forecasts miss
# by this share of the rule's assumption's misses: a model and a rule forecasting about as well
# would otherwise swap every few steps, each swap a step in the correction
GUARD_RETURN = 0.8


class Phase(StrEnum):
    """The Tracker's phase, as the flight log's `phase` column and telemetry's `tracker_phase`."""

    COLLECTING = "collecting"  # a model waits for its first K samples
    CORRECTING = "correcting"
    UNCORRECTED = "uncorrected"  # method none


@dataclass(frozen=True)
class Command:
    """One step's output: the setpoint for the FC and what the flight log records (SI, NED)."""

    t: float  # s, time of step k (the setpoint targets t + dt)
    r: Array  # r(k+1), m: the position setpoint to send
    r_v: Array  # r_v(k+1), m/s
    p_d: Array  # p_d(k+1), the desired position
    v_d: Array  # v_d(k+1)
    c: Array  # c(k+1) = r - p_d, m
    d: Array  # d(k): closest point minus p(k), m
    prediction: Array  # p~(k+1) (paper: under the uncorrected reference); NaN without predictor
    validation: Array  # p~_r(k+1) under r, checked against p(k+1) next step; NaN if none
    valid: bool | None  # s(k): was the last validation prediction within delta (None: unchecked)
    relearn_due: bool  # the monitor asked for a relearn at this step
    fallback: bool  # the guard dropped the predicted correction (NaN or absurd prediction)
    phase: Phase
    ruled: bool = False  # the product guard flew the non-learned rule: the model forecast worse


@dataclass
class _Sent:
    """What step k used and sent, to build its training sample when p(k+1) arrives."""

    p: Array
    v: Array
    a: Array
    sp: Array
    sp_v: Array
    prev_sp: Array
    prev_sp_v: Array
    ref_a: Array
    has_accel: bool  # a(k) was measured (not the first step)


@dataclass(frozen=True)
class _Since:
    """The state's age in steps (L whole, f the fraction beyond) and the setpoints, velocity
    setpoints and reference accelerations (each (L or L + 1, 3)) logged since it was valid;
    rows None: taken as fresh."""

    lag: int
    frac: float
    rows: tuple[Array, ...] | None


_FRESH = _Since(0, 0.0, None)


class Tracker:
    def __init__(self, trajectory: Trajectory, method: Method, cfg: TrackerConfig, *,
                 model: Model | None = None, predictor: Predictor | None = None,
                 correct_z: bool = True) -> None:
        if method.uses_predictor and (model is None) == (predictor is None):
            raise ValueError(f"law {method.law} needs exactly one of a model (adapted in flight) "
                             "or a ready predictor")
        if model is not None and abs(model.dt - cfg.dt) > 1e-9:
            raise ValueError(f"the model was trained at a {model.dt} s step, the Tracker runs at "
                             f"{cfg.dt} s ({cfg.rate_hz} Hz)")
        self.trajectory = trajectory
        self.method = method
        self.cfg = cfg
        self.dt = cfg.dt
        self.meta_model = model if method.uses_predictor else None
        self.predictor: Predictor | None = predictor if method.uses_predictor else None
        self.adapted = False  # the first in-flight adaptation has happened
        la = method.lookahead
        if self.meta_model is not None and la is not None and la.before_k == "prior":
            # the meta-learned prior predicts before K samples exist (it is a model too)
            self.predictor = ModelPredictor(self.meta_model)
        self._adapts_before_k = la is not None and la.before_k == "adapt"
        correct_z = correct_z or method.axes == "xyz"
        self.axes = np.array([0, 1, 2] if correct_z else [0, 1])
        self._mask = np.zeros(3)
        self._mask[self.axes] = 1.0
        fs = model.features if model is not None else None
        self.history = (History(cfg.history_window, fs.n_in, fs.n_out) if fs is not None else None)
        self.relearns = 0  # models installed by relearning (not counting the first adaptation)
        self.fallbacks = 0
        self.training_steps = np.empty(0, dtype=np.intp)  # samples of the last (re)adaptation
        self._k = 0
        self._t = 0.0
        # m along the path: arc length of the closest point to the last observed position
        # (None: start from the clock's point of the path)
        self._progress: float | None = None
        self._p = self._v = self._a = NAN3
        self._v_prev: Array | None = None
        self._d = np.zeros(3)
        self._d_prev = np.zeros(3)
        self._integral = np.zeros(3)  # sum of d(t) since correcting started (clamped)
        self._c = np.zeros(3)
        self._sent: _Sent | None = None
        self._validation = NAN3
        # Latency (methods with `latency: compensate`): the observed state is `_lag` + `_frac`
        # steps old. The setpoints sent since it was valid are known, so samples pair each state
        # with the setpoint that really drove it (with a fraction, the two it spanned, weighted
        # by their time), and forecasts start from it through those setpoints.
        self._lag = 0
        self._frac = 0.0
        self._log: deque[tuple[int, Array, Array, Array]] = deque(maxlen=MAX_LAG_STEPS + 2)
        self._validations: deque[tuple[int, Array]] = deque(maxlen=MAX_LAG_STEPS + 2)
        self._last_r: Array | None = None
        self._miss_ms = 0.0  # running mean square of the validation misses, m^2 (measured monitor)
        self._misses = 0  # validation misses beyond the threshold in a row
        self._model_broke = False  # the last command's model gave a NaN or absurd prediction
        self._valid: bool | None = None
        self._due = False
        self._state_ok = False
        self._a_ok = False
        # The model's measured bias (lookahead `bias: measured`): the last `horizon` steps' inputs
        # and the states they led to, replayed through the model every step
        self._measures_bias = la is not None and la.bias == "measured"
        self._replay: deque[tuple[_Sent, Array]] = deque(maxlen=la.horizon if la else 1)
        # the product guard (lookahead `guard: rule`): the running mean square misses (m^2) of
        # the model's replayed forecasts and of the rule's assumption, and which one flies
        self._guards = la is not None and la.guard == "rule"
        self._keeps_replay = self._measures_bias or self._guards
        self._skill = np.zeros(2)
        self._skill_n = 0
        self._ruling = False  # the guard has handed the correction to the rule
        self._ruled = False  # ... and the last command flew it
        self.rule_steps = 0  # steps the guard flew the rule
        self._bias = np.zeros(3)  # m, observed minus forecast over the horizon's second half
        self._bias_n = 0  # measurements in its running mean (counted up to bias_window_steps)
        self._age = 0.0  # s, how old the last observed state was when it arrived
        self._ages: deque[float] = deque(maxlen=AGE_WINDOW_STEPS)  # the last ages, s
        self._off_grid = False  # the state just observed is too far off the age grid to use
        # the velocity filter (`velocity_filter_s`): the last state as received and its valid
        # time, and the low-passed inconsistency between the positions and the velocities
        self._raw: tuple[float, Array, Array] | None = None
        self._v_fix = np.zeros(3)  # m/s, added to the received velocity

    # ------------------------------------------------------------------ state
    @property
    def lag_steps(self) -> int:
        """Whole setpoint steps the observed state is taken to be old (latency compensation)."""
        return self._lag

    @property
    def velocity(self) -> Array:
        """m/s, NED: the velocity of the state just observed, as the Tracker uses it (filtered
        with `velocity_filter_s`)."""
        return self._v

    @property
    def lag_fraction(self) -> float:
        """The part of a step the observed state is old beyond `lag_steps`, in [0, 1)."""
        return self._frac

    @property
    def ready(self) -> bool:
        """A predictor is available (adapted, or given ready-made)."""
        return self.predictor is not None

    @property
    def correcting(self) -> bool:
        if self.method.law == "none":
            return False
        return self.method.law in ("observed", "lookahead") or self.ready

    def observe(self, t: float, p: npt.ArrayLike, v: npt.ArrayLike, age_s: float = 0.0) -> bool:
        """The state at step k (position m, velocity m/s, NED), valid age_s seconds before t
        (the estimate's output delay and the link's). True when a relearn is due."""
        self._age = max(0.0, float(age_s)) if math.isfinite(age_s) else 0.0
        skew = 0.0  # s, how much older this state is than the grid the Tracker takes states on
        if self.method.latency == "compensate":
            self._lag, self._frac, skew = self._lag_of(self._age)
        self._off_grid = abs(skew) > OFF_GRID_STEPS * self.dt
        p, v = np.asarray(p, dtype=float).copy(), np.asarray(v, dtype=float).copy()
        self._t = float(t)
        self._state_ok = bool(np.isfinite(p).all() and np.isfinite(v).all())
        self._due = False
        self._valid = None
        if not self._state_ok:  # a telemetry glitch: this step flies uncorrected, learns nothing
            self._sent, self._v_prev = None, None
            self._replay.clear()  # the replay needs an unbroken run of steps
            self._raw = None  # and the velocity filter starts again
            return False
        if self.method.velocity_filter_s is not None:
            v = self._filtered_velocity(self._t - self._age, p, v, self.method.velocity_filter_s)
        if self._off_grid:
            # a stale state (a stalled link repeats the last one, older every step) paired with
            # the setpoints of its grid time is a wrong sample and a wrong start for the
            # forecast: it is not learned from or judged, and the correction is held (command)
            self._sent = None
            self._replay.clear()
        elif skew != 0.0:
            # sampling jitter: at 1 m/s a state 20 ms older than the grid is 2 cm behind the
            # state the one-step model pairs with the setpoints; it is moved along its velocity
            p = p + v * skew
        self._a_ok = self._v_prev is not None  # a(k) needs v(k-1)
        a = (v - self._v_prev) / self.dt if self._v_prev is not None else np.zeros(3)
        if self._sent is not None:
            self._learn_and_judge(p, v)
        self._p, self._v, self._a = p, v, a
        self._v_prev = None if self._off_grid else v  # a(k + 1) from a stale v is no rate
        # searched within metres of arc of the vehicle's progress and of the clock's, not
        # over the whole path: a lagging vehicle stays matched to its own pass on a path that
        # loops back, the search passes a hold (no length, some duration) at once, and a
        # vehicle cutting a corner finds the next leg where the clock already is
        traj = self.trajectory
        _, nearest, progress = traj.closest(p, s_hint=self._hint(),
                                            window_m=self.cfg.closest_window_m,
                                            s_clock=traj.arc_length(self._t))
        self._progress = float(progress)
        self._d_prev, self._d = self._d, nearest - p
        if self.correcting and not self._off_grid:  # a stale d, summed again, is no news
            self._integrate(self._d)
        n = len(self.history) if self.history is not None else 0
        if self.meta_model is not None and not self.adapted and self.history is not None \
                and (n >= self.cfg.support_k or (self._adapts_before_k and n > 0)):
            # the first K samples; before them (before_k: adapt) every sample so far
            x, y, steps = self.history.first(min(n, self.cfg.support_k))
            self.predictor = ModelPredictor(self.meta_model.adapt(x, y))
            self._bias_n = self._skill_n = 0  # another model: its own bias and skill
            self.adapted = n >= self.cfg.support_k
            self.training_steps = steps
        elif (self._valid is False and self.method.monitor is not None
              and self.method.monitor.relearn and self.meta_model is not None):
            self._due = True
        return self._due

    def _learn_and_judge(self, p: Array, v: Array) -> None:
        """The sample the last command's state and this one make; the monitor's s(k)."""
        assert self._sent is not None
        self._record(p, v)
        if self._keeps_replay:  # the other methods keep no replay
            if self._sent.has_accel:
                self._replay.append((self._sent, p))
            else:
                self._replay.clear()
        monitor = self.method.monitor
        if monitor is not None and self._model_broke:
            self._valid = False  # a NaN or absurd prediction is a wrong one: relearn
        elif monitor is not None and not np.isnan(validation := self._validation_of(p)).any():
            miss = np.abs(validation - p)  # max first: a wild model's square overflows
            self._valid = self._judge(miss, monitor)

    def _filtered_velocity(self, valid_s: float, p: Array, v: Array, tau_s: float) -> Array:
        """The received velocity plus the low-passed (time constant tau_s) difference between
        the positions' rate and the velocities': a complementary filter. An estimator that
        publishes a velocity consistent with its positions (v the rate of p) passes unchanged,
        to the trapezoid rule's error; one whose velocity error is its own (a separate drift, a
        few cm/s for a second) gets it taken out at low frequency by the positions, and the
        positions' noise is kept out at high frequency by the velocities. On F1* PD under
        `vision` best's forecasts from the received velocity flew 1.93 cm, from the true one
        1.75, from this one 1.83 (docs/results/estimates.md)."""
        raw = self._raw
        if raw is not None and valid_s <= raw[0]:  # the same state again (a stall), or older
            return np.asarray(v + self._v_fix)
        self._raw = (valid_s, p, v)
        if raw is None or valid_s - raw[0] > MAX_GAP_STEPS * self.dt:
            self._v_fix = np.zeros(3)  # the first state, or after a gap
            return v
        span = valid_s - raw[0]
        mismatch = (p - raw[1]) / span - 0.5 * (v + raw[2])
        self._v_fix = self._v_fix + (1.0 - math.exp(-span / tau_s)) * (mismatch - self._v_fix)
        return np.asarray(v + self._v_fix)

    def _lag_of(self, age_s: float) -> tuple[int, float, float]:
        """Steps the state is old (whole, and the fraction beyond), from the median age of about
        the last second, and how much older (s) this state is than that median. In flight the
        age jitters with the telemetry's sampling and the link; the one-step model needs states
        a step apart, so they are taken to be valid on a grid one step apart, at the typical
        age. A constant delay (the estimator's, the evaluator's) gives its exact age from the
        first samples on; the median ignores a first sample of a delayed stream that came fresh
        (a mean held on to it, and the model adapted on K samples paired with the wrong
        setpoints)."""
        self._ages.append(age_s)
        grid_s = statistics.median(self._ages)
        # to a millionth of a step: 0.15 s / 0.05 s is 2.9999999999999996, three whole steps
        steps = round(min(grid_s / self.dt, float(MAX_LAG_STEPS)), 6)
        lag = math.floor(steps)
        return lag, steps - lag, age_s - grid_s

    def _judge(self, miss: Array, monitor: Monitor) -> bool:
        """s(k): is the last validation prediction's miss (per axis, m) within the monitor's
        threshold? `measured`: the threshold follows the miss level of this flight."""
        if monitor.level == "fixed":
            return bool(miss.max() <= monitor.delta_m and miss @ miss <= monitor.delta_m ** 2)
        if miss.max() > 10 * monitor.delta_max_m:
            self._misses = monitor.consecutive  # absurd: no need to wait
            return False
        m2 = float(miss @ miss)
        limit = min(monitor.delta_max_m,
                    max(monitor.delta_m, monitor.sigmas * math.sqrt(self._miss_ms)))
        self._miss_ms += (m2 - self._miss_ms) / monitor.window_steps  # after the test: no self-vote
        self._misses = self._misses + 1 if m2 > limit * limit else 0
        return self._misses < monitor.consecutive

    def _validation_of(self, p: Array) -> Array:
        """The validation prediction made for the state just observed (made _lag + 1 steps ago)."""
        if self._lag == 0:
            return self._validation
        made_at = self._k - self._lag - 1
        for k, value in self._validations:
            if k == made_at:
                return value
        return NAN3

    def _sent_since(self) -> _Since:
        """The setpoints logged since the observed state was valid (once per command): the
        state observed at step k was valid at t(k) - (L + f) dt, and the setpoint sent at step
        j holds from t(j) to t(j + 1), so the steps from its valid time span the L setpoints
        sent since and, with a fraction f, the one before. Before the flight has sent as many,
        the state is taken as fresh."""
        lag, frac = self._lag, self._frac
        first = self._k - lag - (frac > 0.0)
        if first == self._k:
            return _FRESH
        rows = [e for e in self._log if e[0] >= first]
        if len(rows) < self._k - first:  # the flight is younger than the state's age
            return _FRESH
        return _Since(lag, frac, tuple(np.array([e[i] for e in rows]) for i in (1, 2, 3)))

    @staticmethod
    def _inputs(since: _Since, sp: Array, sp_v: Array,
                ref_a: Array) -> tuple[Array, Array, Array]:
        """The inputs that drive the observed state on from its valid time, one per step
        (L + n, 3 each), given the n setpoints to send from now on: each step spans the last f
        of one setpoint and the first 1 - f of the next, so its input is their time-weighted
        mean."""
        if since.rows is None:
            return sp, sp_v, ref_a
        frac = since.frac
        seq = [np.vstack([old, now]) for old, now in zip(since.rows, (sp, sp_v, ref_a),
                                                          strict=True)]
        if frac > 0.0:
            seq = [frac * x[:-1] + (1.0 - frac) * x[1:] for x in seq]
        return seq[0], seq[1], seq[2]

    def _record(self, p: Array, v: Array) -> None:
        s = self._sent
        if s is None or self.history is None or self.meta_model is None or not s.has_accel:
            return
        fs = self.meta_model.features
        one = StepInputs(s.p[None], s.v[None], s.a[None], s.sp[None], s.sp_v[None],
                         s.prev_sp[None], s.prev_sp_v[None], s.ref_a[None])
        self.history.append(fs.x(one)[0], fs.y(s.p[None], s.v[None], p[None], v[None], self.dt)[0],
                            self._k - 1 - self._lag)

    def _integrate(self, d: Array) -> None:
        ki = self.method.gains.ki
        self._integral = self._integral + d * self._mask
        if ki > 0:  # clamp the integral's share of c, not the sum itself
            self._integral = clamp_norm(self._integral, self.cfg.limits.integral_max_m / ki)

    # ------------------------------------------------------------------ relearning
    def relearn_job(self) -> RelearnJob:
        if self.history is None:
            raise RuntimeError("this Tracker has no model to relearn")
        x, y, steps = self.history.arrays()
        return RelearnJob(x, y, steps, self.cfg.support_k, seed=self.relearns)

    def install(self, result: Relearned) -> None:
        """Swap in a relearned model (atomic: the next command uses it)."""
        self._misses = 0
        self.predictor = ModelPredictor(result.model)
        self._bias_n = 0
        self._skill_n = 0  # another model: its own skill
        self.training_steps = result.steps
        self.relearns += 1

    # ------------------------------------------------------------------ command
    def command(self) -> Command:
        lim = self.cfg.limits
        t_next = self._t + self.dt
        pd_, vd_, ad_ = self.trajectory.sample(t_next)
        law = self.method.law
        prediction, fallback = NAN3, False
        self._ruled = False
        prev_sp = self._sent.sp if self._sent is not None else pd_
        prev_sp_v = self._sent.sp_v if self._sent is not None else vd_
        now = Now(self._p, self._v, self._a, prev_sp, prev_sp_v)
        since = self._sent_since()
        c = np.zeros(3)
        if not self._state_ok or law == "none":
            pass
        elif law == "observed":
            c = pid(self._d, self._d_prev, self._integral, self.method.gains)
        elif law == "paper" and self.predictor is not None:
            prediction = self._predict(now, pd_, vd_, ad_)
            if self._absurd(prediction):
                fallback = True
            else:
                _, nearest, _ = self.trajectory.closest(
                    prediction, s_hint=self._hint(), window_m=self.cfg.closest_window_m,
                    s_clock=self.trajectory.arc_length(t_next))
                d_pred = (nearest - prediction) * self._mask
                c = pid(d_pred, self._d, self._integral + d_pred, self.method.gains)
        elif law == "lookahead":
            c, prediction, fallback = self._lookahead_or_held(now, t_next, since)
        c = self._limit(c * self._mask)
        r = pd_ + c
        if self.method.velocity == "feedforward" or self._last_r is None or not self.correcting:
            r_v = vd_ + (c - self._c) / self.dt
        else:  # the paper: r_v(k+1) = (r(k+1) - r(k)) / dt
            r_v = (r - self._last_r) / self.dt
        r_v = clamp_norm(r_v, lim.speed_max_m_s)
        validation = NAN3
        self._model_broke = fallback
        driving = self._inputs(since, r[None], r_v[None], ad_[None])
        if self.predictor is not None and self._state_ok and not self._off_grid and law != "none":
            validation = self._predict(now, *driving)
            if not np.isfinite(validation).all():
                validation = NAN3
                self._model_broke = True
        self.fallbacks += fallback
        self.rule_steps += self._ruled
        self._validation = validation
        self._validations.append((self._k, validation))
        self._log.append((self._k, r, r_v, ad_))
        self._last_r = r
        self._c = c
        if self._state_ok and not self._off_grid:  # what drives the observed state to the next
            sp, sp_v, sp_a = (x[0] for x in driving)
            self._sent = _Sent(self._p, self._v, self._a, sp, sp_v, prev_sp, prev_sp_v, sp_a,
                               has_accel=self._a_ok)
        self._k += 1
        phase = (Phase.UNCORRECTED if law == "none" else
                 Phase.CORRECTING if self.ready or law == "observed" else Phase.COLLECTING)
        return Command(self._t, r, r_v, pd_, vd_, c, self._d, prediction, validation,
                       self._valid, self._due, fallback, phase, self._ruled)

    def _hint(self) -> float:
        """m along the path about which the closest point is searched."""
        if self._progress is None:
            return self.trajectory.arc_length(self._t)
        return self._progress

    def _predict(self, now: Now, sp: Array, sp_v: Array, ref_a: Array) -> Array:
        """Where the vehicle is after the setpoint sequences (n, 3) (or one setpoint, (3,))."""
        assert self.predictor is not None
        if sp.ndim == 1 or len(sp) == 1:
            out: Array = self.predictor.rollout(now, sp.reshape(1, 1, 3), sp_v.reshape(1, 1, 3),
                                                ref_a.reshape(1, 1, 3))[0, 0]
            return out
        with np.errstate(all="ignore"):
            path = self.predictor.rollout(now, sp[None], sp_v[None], ref_a[None])[0]
        return np.asarray(path[-1])

    def _absurd(self, prediction: Array, steps: int = 1) -> bool:
        if not np.isfinite(prediction).all():
            return True
        drift = np.abs(prediction - self._p - self._v * self.dt * steps)
        limit = self.cfg.limits.prediction_jump_max_m
        return bool(drift.max() > limit or drift @ drift > limit * limit)

    def _lookahead_or_held(self, now: Now, t_next: float,
                           since: _Since) -> tuple[Array, Array, bool]:
        """The look-ahead law's correction, its forecast's first step and the guard's verdict."""
        if self._off_grid:
            return self._c, NAN3, False  # a stale state: nothing new to correct by
        c = pid(self._d, self._d_prev, self._integral, self.method.gains)
        if self.predictor is None:  # from K samples on, the look-ahead takes over from c(k)
            return c, NAN3, False
        return self._lookahead(now, t_next, c, since)

    def _lookahead(self, now: Now, t_next: float, rule: Array,
                   since: _Since) -> tuple[Array, Array, bool]:
        """The next correction from the model's forecast over the horizon, the correction held;
        with a lag, the forecast starts at the observed state and replays the pending setpoints."""
        la = self.method.lookahead
        assert la is not None
        assert self.predictor is not None
        ahead = self.dt * np.arange(la.horizon)
        p_d, v_d, a_d = self.trajectory.sample(t_next + ahead)
        lag, frac = since.lag, since.frac
        inputs = self._inputs(since, p_d + self._c, v_d, a_d)
        replay = isinstance(self.predictor, ModelPredictor) and len(self._replay) == la.horizon
        with np.errstate(all="ignore"):
            if not replay:
                expected = self.predictor.rollout(now, *(x[None] for x in inputs))[0][lag:]
            else:
                expected = self._forecast_and_replay(now, inputs)[lag:]
        if not np.isfinite(expected).all() or self._absurd(expected[0], lag + 1):
            return rule, expected[0], True  # the guard: the non-learned rule flies this step
        if self._ruling:  # the product guard: this model forecasts worse than the rule assumes
            self._ruled = True
            return rule, expected[0], False
        # the forecast lies on the observed state's time grid, a fraction of a step before the
        # setpoints' grid: it is compared with the path at its own times
        t_fore = t_next - frac * self.dt + ahead
        bias, path_v = self._applied_bias(), None
        if la.error == "path":  # searched from the vehicle's progress to each forecast time's
            traj = self.trajectory  # point on the path, as d(k) is
            t_near, target, _ = traj.closest(expected, s_hint=self._hint(),
                                             window_m=self.cfg.closest_window_m,
                                             s_clock=traj.arc_lengths(t_fore))
            if bias is not None:
                path_v = traj.sample(t_near)[1]
        elif frac == 0.0:
            target = p_d
        else:
            target = self.trajectory.sample(t_fore)[0]
        c = lookahead_step(self._c, target, expected, self._d, self._mask, la.step_gain,
                           self.method.gains.ki, bias,
                           first=0 if la.averaged == "horizon" else None, path_v=path_v)
        return c, expected[0], False

    def _forecast_and_replay(self, now: Now, forecast: tuple[Array, Array, Array]) -> Array:
        """The forecast (lag + H, 3) from `now`, and, in the same rollout, the replay of the last
        H steps from the state observed H steps ago through the setpoints that drove it; the
        replay's miss against the states observed since updates the measured bias."""
        assert isinstance(self.predictor, ModelPredictor)
        assert self.method.lookahead is not None
        window = self.method.lookahead.bias_window_steps
        first = self._replay[0][0]
        start = Now(first.p, first.v, first.a, first.prev_sp, first.prev_sp_v)
        length = len(forecast[0])
        past = [np.array([getattr(e[0], name) for e in self._replay])
                for name in ("sp", "sp_v", "ref_a")]
        past = [np.vstack([x, np.repeat(x[-1:], length - len(x), axis=0)]) for x in past]
        out = self.predictor.rollouts([now, start], *(np.stack([f, q]) for f, q in
                                                      zip(forecast, past, strict=True)))
        horizon = len(self._replay)
        half = horizon // 2
        observed = np.array([e[1] for e in self._replay])
        if self._guards:
            self._judge_skill(observed, out[1, :horizon], first.p + past[0][:horizon] - first.prev_sp,
                              past[1][:horizon])
        if not self._measures_bias:
            return np.asarray(out[0])
        miss = (observed[half:] - out[1, half:horizon]).mean(axis=0) * self._mask
        if np.isfinite(miss).all() and float(np.abs(miss).max()) < self.cfg.limits.prediction_jump_max_m:
            self._bias_n = min(self._bias_n + 1, window)
            self._bias = self._bias + (miss - self._bias) / self._bias_n
        return np.asarray(out[0])

    def _judge_skill(self, observed: Array, model: Array, rule: Array, sp_v: Array) -> None:
        """The product guard's verdict from one replay (each (H, 3), m): the model's forecast of
        the states observed over the last horizon, and the rule's, which takes the vehicle to
        follow every shift of its setpoint at once with the offset it had at the start (a PID
        on the observed deviation is the right law for exactly that vehicle). Their mean square
        misses are averaged over `guard_window_steps`; the rule flies while the model's is the
        larger, and the model again once it is below GUARD_RETURN of the rule's. With the
        look-ahead's error from the path only the misses across it count (along the velocity
        setpoints sp_v, (H, 3) m/s, a lagging cascade's forecasts miss by decimetres that the
        law ignores)."""
        la = self.method.lookahead
        assert la is not None
        misses = np.stack([observed - model, observed - rule]) * self._mask
        if la.error == "path":
            misses = across(misses, sp_v)
        m2 = (misses ** 2).sum(axis=2).mean(axis=1)
        if not np.isfinite(m2).all():
            return  # a wild replay: the NaN and absurdity guards have it
        self._skill_n = min(self._skill_n + 1, la.guard_window_steps)
        self._skill = self._skill + (m2 - self._skill) / self._skill_n
        if self._skill_n < la.guard_window_steps:
            return  # not judged on a few steps: the first replays span an adaptation's transient
        model_ms, rule_ms = float(self._skill[0]), float(self._skill[1])
        self._ruling = model_ms > rule_ms if not self._ruling else model_ms > GUARD_RETURN * rule_ms

    def _applied_bias(self) -> Array | None:
        """The measured bias the forecast is corrected by (None: not measured long enough)."""
        la = self.method.lookahead
        # not before the window is full: the first replays after an adaptation span the
        # transient it ended, and on one 3 s tuning flight the gust they caught was chased
        if la is None or self._bias_n < la.bias_window_steps:
            return None
        return self._bias

    def _limit(self, c: Array) -> Array:
        """|c| <= correction_max and |c(k+1) - c(k)| <= correction_speed_max * dt, and the
        vertical step within the look-ahead's vertical_rate_max * dt where it sets one."""
        lim = self.cfg.limits
        c = clamp_norm(c, lim.correction_max_m)
        c = self._c + clamp_norm(c - self._c, lim.correction_speed_max_m_s * self.dt)
        la = self.method.lookahead
        if la is not None and la.vertical_rate_max_m_s is not None:
            step = la.vertical_rate_max_m_s * self.dt
            c[2] = self._c[2] + min(max(c[2] - self._c[2], -step), step)
        return c
