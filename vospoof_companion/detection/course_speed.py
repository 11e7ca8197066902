"""Course and speed against references a GPS spoofer does not control: the compass and the altitude.

The paper's measures compare shapes after a conformal fit, which absorbs any rotation and scale constant
inside the window: a sustained redirection or speed change is invisible once its onset has left the
window. But the fit's rotation, less the compass yaw, is the angle between the GPS course and the
camera's (`WindowResult.course_offset_deg`), and its scale, with the height above ground, is GPS distance
over camera distance (`WindowResult.log_scale`). Both are constant while GPS is genuine (camera mounting,
declination, altitude bias), so each is compared with a reference learned over a trusted period after the
first judged window (or configured), per window ("course", "speed") and accumulated by a CUSUM
("course_cusum", "speed_cusum") so that a 1 deg redirection adds up and stays flagged while it lasts.

Course is measured on the window's straight, steady *steps* (`detection/window.py`): the camera's track
turns little into and out of them and its speed is steady there, so a window holding a turn or a stop
still contributes its straight legs, while in a turn or an acceleration a residual GPS-to-camera time
offset would turn the GPS course. Speed compares the distances between the window's ends, which a time
offset moves only along the track; its CUSUM is fed the same over the window's newer half, which is
half news to the previous window, so a speed change reaches it in (k-1)/2 keyframes, not k - 1.
A window whose judged span (straight steps for course, the chord for speed) is less than
`reference_span_m` weighs proportionally less (GPS noise over a shorter span); below `MIN_WEIGHT` it is
not judged for that measure at all. Speed is judged only over level ground (`level_mismatch`), where
the altitude is the height of the ground the camera sees.

Turns, which course leaves out, are judged by how much more the GPS track turns than the camera's per
step ("turn", `WindowResult.turn_excess_deg`, weighted by its span as course is) and its CUSUM
("turn_cusum", in metres, each pair of steps fed once: `_pair_across`), where the camera-to-GPS time
offset is known. No reference is learned for it: the fit's
rotation, the mounting and the compass cancel in a heading *change*, and so does a constant time offset
in a steady turn; what is left (VO's rotation error, hundredths of a degree a step) is below its
allowance, and a learned reference would let a spoofer who starts in the trusted period set it.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass

from vospoof_companion.detection.params import DetectorParams
from vospoof_companion.detection.sequential import Cusum, Series, Span, estimate_joint
from vospoof_companion.detection.types import ChangePoint, SpeedSteps, WindowResult

# windows spanning less than this fraction of `reference_span_m` (hover, slow flight) are not judged for
# course and speed, nor learned from: their angle and scale are mostly GPS noise
MIN_WEIGHT = 0.3
PROVISIONAL = 3  # windows before a reference being learned is used
# the speed reference learns from windows whose ends the camera flies this close in speed (log)
MAX_END_SPEED_CHANGE = 0.1
CUSUMS = ("course_cusum", "speed_cusum", "turn_cusum")
# the turn CUSUM's samples are clipped to this share of its threshold: one pair's GPS error is a second
# difference of three fixes, heavy-tailed (a clean rendered orbit's reached 1.8 m, a 5 deg excess at
# 21 m), and the bends of a corridor that a spoof turns bring 0.4-0.9 m each
TURN_CLIP = 0.5
# course samples kept for its change point: a 1 deg redirection at 4 m/s took 98 steps to declare
COURSE_HISTORY = 256


@dataclass(frozen=True)
class HeldPair:
    """A straight pair held for the turn CUSUM until the next turning pair (`_hold_bridge`): its
    excess (degrees, signed as a clockwise turn's), length, middle keyframe's time and stretch."""

    excess_deg: float
    length_m: float
    vertex_s: float
    span: Span


class Reference:
    """A genuine-GPS constant: configured, or learned as the median over the trusted period's windows.

    While it is being learned, the median so far (from `PROVISIONAL` windows on) is the reference, so a
    spoof that starts soon after take-off is judged too; a window departing from it by more than `accept`
    is judged but not learned from. Angles (`angle`) are taken relative to the first sample, so a camera
    mounted backwards (+-180) is fine.
    """

    def __init__(
        self,
        fixed: float | None,
        learn_s: float,
        min_windows: int,
        accept: float,
        angle: bool = False,
        learn_m: float = 0.0,
    ) -> None:
        self.value = fixed
        self._learn_s, self._min, self._accept, self._angle = learn_s, min_windows, accept, angle
        self._learn_m = learn_m
        self._samples: list[float] = []
        self._second: list[float] = []  # samples not to be learned from, but better than none

    def departure(
        self, t0: float, t: float, x: float, track_m: float = 0.0, learn: bool = True
    ) -> tuple[float | None, bool]:
        """x less the reference (None: too early to tell) at window time t (t0: the first judged
        window's; `track_m`: the track flown since, as `learn_m` counts it; `learn`: whether x is a
        sample to learn from, or only one to use while too few of those have been seen), and whether
        the reference has just become final."""
        if self.value is not None:
            return self._less(x, self.value), False
        ref = self.current()
        dev = None if ref is None else self._less(x, ref)
        if dev is None or abs(dev) <= self._accept:
            (self._samples if learn else self._second).append(x)
        if t - t0 > self._learn_s and len(self._samples) >= self._min and track_m >= self._learn_m:
            self.value = self._median()
            return dev, True
        return dev, False

    @property
    def samples(self) -> int:
        return len(self._samples) + len(self._second)

    def current(self) -> float | None:
        """The reference in use: final, or provisional (None while too few windows have been seen)."""
        if self.value is not None:
            return self.value
        if len(self._samples) >= PROVISIONAL:  # the better samples, once there are enough of them
            return self._median()
        either = self._samples + self._second
        return median(either, self._angle) if len(either) >= PROVISIONAL else None

    def _median(self) -> float:
        return median(self._samples, self._angle)

    def _less(self, x: float, ref: float) -> float:
        return _wrap(x - ref) if self._angle else x - ref


class CourseSpeed:
    """Adds the course and speed measures to judged windows, fed in order (state: references, CUSUMs).
    It completes each window's `measures` and `flags` in place, before the detector
    hands the window out: feed it fresh windows from `judge_window`, each once."""

    def __init__(self, params: DetectorParams) -> None:
        p = self.p = params
        t = p.thresholds
        # a window departing from the reference by more than the measure's threshold is not learned
        # from; a measure without one (null: dropped) never flags, and learns from every window
        self.course = Reference(
            p.course_offset_deg,
            p.learn_s,
            p.learn_min_windows,
            t.get("course", math.inf),
            angle=True,
            learn_m=p.learn_course_m,
        )
        self._course_m = 0.0  # straight, steady track judged so far (each window's news step)
        self._run_end: float | None = None  # when the last step fed to the course CUSUM ended
        self.speed = Reference(p.speed_log_scale, p.learn_s, p.learn_min_windows, t.get("speed", math.inf))
        # when the last stretch fed to the speed CUSUM ended, and the camera's speed over its last step
        self._speed_run: tuple[float | None, float] = (None, 0.0)
        self._speed_prev: tuple[float, float, float] | None = None  # its sample, allowance and start
        # one window adds less than the CUSUM's threshold: an outlier cannot declare alone, two can;
        # each sample comes with the stretch of track it was measured over, for the change point
        # course's in metres of track across its reference course, the allowance an angle (per metre)
        self._course_cusum = Cusum(
            math.radians(p.course_allowance_deg), t.get("course_cusum", math.inf), p.window
        )
        # its change point is fitted to the steps it is fed and to the windows' course departures
        # (degrees, each window's straight steps: they overlap, so a change reaches them as the ramp
        # the fit knows, and a corner's windows still judge their straight legs where the sum is fed
        # no step), both kept as measured (course offset, length or weight, span) so that the fit
        # measures every sample against the same reference
        self._course_steps: deque[tuple[float, float, Span]] = deque(maxlen=COURSE_HISTORY)
        self._course_windows: deque[tuple[float, float, Span]] = deque(maxlen=COURSE_HISTORY)
        # speed's in metres of track along it, the allowance a fraction (per metre)
        self._speed_cusum = Cusum(p.speed_allowance, t.get("speed_cusum", math.inf), p.window)
        # turn's in metres too: each window's news pair once, the allowance an angle (per metre)
        self._turn_cusum = Cusum(
            math.radians(p.turn_allowance_deg), t.get("turn_cusum", math.inf) * TURN_CLIP, p.window
        )
        self._turn_run: tuple[float, bool] | None = None  # the last pair fed: its newest time, its sign
        self._held: HeldPair | None = None  # a straight pair just after it (`_hold_bridge`)
        self._t0: float | None = None
        self._trusted_over = False
        self._use_course = bool({"course", "course_cusum"} & set(t))
        self._use_speed = bool({"speed", "speed_cusum"} & set(t))
        self._use_turn = bool({"turn", "turn_cusum"} & set(t))
        self.just_learned: dict[str, float] = {}
        self.not_learned: dict[str, str] = {}

    def update(self, w: WindowResult) -> WindowResult:
        self.just_learned, self.not_learned = {}, {}
        if not w.judged or not (self._use_course or self._use_speed or self._use_turn):
            return w
        if self._t0 is None:
            self._t0 = w.center_time_s
        extra: dict[str, float] = {}
        whole = Span(w.start_time_s, w.end_time_s, w.where, w.newest)
        weight = self._weight(w.course_span_m)
        self._course_m += w.step_span_m or 0.0
        if self._use_course and w.course_offset_deg is not None and weight >= MIN_WEIGHT:
            dev = self._departure(self.course, "course_offset_deg", w, w.course_offset_deg, self._course_m)
            if dev is not None:
                extra["course"] = abs(dev * weight)
                self._course_windows.append((w.course_offset_deg, weight, whole))
        if self._use_course:
            self._step_across(w, extra)
        _carry(extra, "course_cusum", self._course_cusum)
        weight = self._weight(w.gps_span_m)
        level = w.level_mismatch is not None and abs(w.level_mismatch) <= self.p.max_level_mismatch
        if self._use_speed and w.log_scale is not None and level and weight >= MIN_WEIGHT:
            dev = self._departure(self.speed, "speed_log_scale", w, w.log_scale, learn=_even(w))
            if dev is not None:
                extra["speed"] = abs(dev * weight)
            self._step_along(w, extra)
        _carry(extra, "speed_cusum", self._speed_cusum)
        weight = self._weight(w.turn_span_m)
        if self._use_turn and w.turn_excess_deg is not None and weight >= MIN_WEIGHT:
            extra["turn"] = abs(w.turn_excess_deg * weight)
        if self._use_turn:
            self._pair_across(w, extra)
        _carry(extra, "turn_cusum", self._turn_cusum)
        self._end_of_trust(w.center_time_s - self._t0)
        # completed in place: the window is the detector's own until `Detector.update` returns it
        w.measures.update(extra)
        thresholds = self.p.thresholds
        for m, v in extra.items():
            if m in thresholds:
                w.flags[m] = v > thresholds[m]
        return w

    def change_point(self, name: str) -> ChangePoint | None:
        """Where the departure a CUSUM (`CUSUMS`) holds began, fitted to its recent samples now: asked
        when it declares (the fit is too dear for every window)."""
        if name == "course_cusum":
            return self._course_change()
        cusums = {"speed_cusum": self._speed_cusum, "turn_cusum": self._turn_cusum}
        cusum = cusums.get(name)
        return None if cusum is None else cusum.change_point

    def _course_change(self) -> ChangePoint | None:
        """Course's change point: one fit (`estimate_joint`) to the steps the CUSUM was fed and to the
        windows' departures, over the whole kept history, every sample measured against the reference
        in use now. Before, each was fitted alone from where its sum last left zero, and the later of
        the two taken: on the campaign's small redirections the sum had often left zero after the
        onset (a fit that cannot see it puts it late, 30-170 s on 1-2 deg), the samples were measured
        against a reference still being learned (it absorbed part of the departure: not the constant
        offset the fit allows for), and the later of two noisy fits is late."""
        ref = self.course.current()
        if ref is None or not (self._course_steps or self._course_windows):
            return None
        steps = Series(
            [length * math.sin(math.radians(_wrap(o - ref))) for o, length, _ in self._course_steps],
            [span for *_, span in self._course_steps],
            self._course_cusum.clip,
        )
        windows = Series(
            [_wrap(o - ref) * weight for o, weight, _ in self._course_windows],
            [span for *_, span in self._course_windows],
            self.p.thresholds.get("course", math.inf),
        )
        c = self._course_cusum
        if c.value > 0:
            sign = 1.0 if c.high >= c.low else -1.0
        else:  # declared by the windows' votes alone: their recent departure's sign
            sign = 1.0 if sum(windows.xs[-self.p.window :]) >= 0 else -1.0
        return estimate_joint([steps, windows], sign)

    def _step_across(self, w: WindowResult, extra: dict[str, float]) -> None:
        """The course CUSUM's sample: how far the window's news (its second newest step, which no other
        window feeds) takes the GPS across the course the camera's step and the reference give, metres.
        Summed, these are the GPS track's departure across the camera's, each metre counted once: GPS
        error wanders by metres and comes back (its steps' parts telescope), where a redirection of
        theta adds theta x distance for as long as it lasts. The allowance is an angle times the step
        (the reference's own error, a few tenths of a degree) plus a speed times its duration: GPS
        error wanders with time, not distance (a metre in a minute), which at 3-6 m/s is many degrees
        over a short run."""
        ref, offset, length, times = self.course.current(), w.step_offset_deg, w.step_span_m, w.step_time_s
        if ref is None or offset is None or not length or times is None:
            return
        across = length * math.sin(math.radians(_wrap(offset - ref)))
        self._course_steps.append((offset, length, Span(times[0], times[1], w.where, w.newest)))
        allowance = self._course_cusum.allowance * length + self.p.course_allowance_mps * (
            times[1] - times[0]
        )
        if times[0] != self._run_end:  # a new run: its first fix's error is fresh
            allowance += self.p.course_allowance_run_m
        self._run_end = times[1]
        extra["course_cusum"] = self._course_cusum.update(across, allowance=allowance)

    def _pair_across(self, w: WindowResult, extra: dict[str, float]) -> None:
        """The turn CUSUM's sample: the window's news pair (its second newest, which no other window
        feeds), how far its GPS track lands beside where the GPS track before it, turned as the camera
        turned, would put it (metres: the pair's shorter step times the sine of its excess, signed as
        the turn), the excess measured between the two-step chords either side (`window._pair_excess`).

        Derivation. A step's excess angle (GPS less camera) is its cross-track GPS error c over its
        length L, and a pair's excess the change of that angle: times L, c_after - c_before. With
        single steps that is a second difference of three fixes' errors, sqrt(6) x the white error a
        fix (0.2 m in the simulator: 0.49 m); between two-step chords, whose cross-track error is that
        of their end fixes while a turn's excess is not shared, half of it (0.24 m). Along a run of
        consecutive pairs turning one way the errors telescope to the run's end chords', however long
        the run. Fed each window's mean instead, as it once was, each pair's noise was counted in the
        k - 2 windows holding it, and a clean 14 m/s orbit declared 3 times in 20 min. Each run is
        charged `turn_allowance_run_m` (0.2 m) once, and every pair the angle `turn_allowance_deg`
        (0.3 deg) times L: inside a run the sum restarts from its lowest point (the CUSUM's
        max(0, ...)), so what it holds is the error now less the run's lowest so far, which that
        per-pair charge keeps from reaching back far; it also covers VO's rotation error, which grows
        along a run. That per-pair charge is at least `turn_allowance_pair_m` (0.09 m, the angle's at
        17 m steps): the error it holds back is the chords' end fixes', metres whatever L, so below 17 m
        the angle alone charged less for the same noise, and more pairs a minute (a clean rendered
        corridor of 10.6 m steps, the campaign's clean-video-00092, reached 99.7 % of the threshold,
        and 10 % of 200 draws of its GPS noise declared, 4 % with this). An isolated pair of 20 m
        steps is charged 0.3 m; the threshold is 2 m, and a sample is clipped to half of it
        (`TURN_CLIP`). A turn exaggerated by the ratio r adds (r - 1) x the camera's turn x L: a
        corridor's bend of 10-40 deg at x1.1 or x0.9 about 0.75 m (20 m steps), an orbit's pair twice
        its own (its neighbours turn too: 0.9 m a pair at 21 m steps on 100 m radius).

        A run that turns the other way from the chord the last run ended on (its first pair starts at
        the keyframe the last pair ended at: a chord spans the two keyframes either side of a pair) is
        charged the run's allowance twice: that chord's error enters the two runs with the same sign
        (each signed as it turns), added, not fresh. A zigzag of 20 deg every second 20 m step,
        charged as if fresh, went over the threshold on 13 of 200 clean seeds
        (`benchmarks/turn_runs.py`). With the two pairs' middles three keyframes apart (not two) the
        chords share no fix (0 of 200, as five apart); four apart they share one, which cancels (it
        enters the two with opposite signs)."""
        if w.turn_bridge_deg is not None:
            self._hold_bridge(w)
            return
        deg, signed_m, times = w.turn_pair_deg, w.turn_pair_m, w.turn_pair_time_s
        held, self._held = self._held, None
        if deg is None or not signed_m or times is None:
            return
        length, sign = abs(signed_m), signed_m > 0
        allowance = self._pair_allowance(length)
        reached = 0.0  # the sum after the held pair: a crossing there counts, as in its own window
        if held and held.span.end_s == times[1] and self._turn_run == (held.vertex_s, sign):
            x = held.length_m * math.sin(math.radians(held.excess_deg if sign else -held.excess_deg))
            reached = self._turn_cusum.update(x, held.span, self._pair_allowance(held.length_m))
            self._turn_run = (times[1], sign)  # the run goes on through it
        if self._turn_run != (times[1], sign):  # a new run: its first step's error is fresh ...
            allowance += self.p.turn_allowance_run_m
            if self._turn_run == (times[0], not sign):  # ... unless it turns back from the last run's
                allowance += self.p.turn_allowance_run_m  # end chord, whose error is then in both
        self._turn_run = (times[2], sign)
        span = Span(times[0], times[2], w.where, w.newest)
        value = self._turn_cusum.update(length * math.sin(math.radians(deg)), span, allowance)
        extra["turn_cusum"] = max(value, reached)

    def _pair_allowance(self, length: float) -> float:
        return max(self._turn_cusum.allowance * length, self.p.turn_allowance_pair_m)

    def _hold_bridge(self, w: WindowResult) -> None:
        """Hold a straight pair that follows a run of turning pairs until the next turning pair says
        whether the run goes on through it.

        Why. A corridor's bends turning one way are runs a straight pair apart; fed as runs of their
        own, each starts from fresh chord errors (charged `turn_allowance_run_m`), and the half of
        each end vertex's excess that the straight pair's chords carry is never fed (inside a run
        every vertex's excess counts twice: whole at its own pair, half at each neighbour's). Fed the
        straight pair between them too, the bends are one run: the GPS errors telescope through it
        to the run's end chords, as inside a bend, and every vertex counts twice. So where the next
        turning pair turns the same way, the held pair is fed before it, signed as the run, charged a
        pair's allowance and no run's; where it turns the other way, or anything else comes first,
        it is dropped. One straight pair, not more: the bends either side of a single one count
        twice whatever the spoofer does there, so a run through it gathers at least what the two
        runs would; through two, a spoofer could turn each bend more and unwind it on the straight
        vertices, the run's sum then 0 where two runs gather each bend's excess."""
        deg, length, times = w.turn_bridge_deg, w.turn_bridge_m, w.turn_bridge_time_s
        self._held = None
        if deg is None or not length or times is None or self._turn_run is None:
            return
        if self._turn_run[0] == times[1]:  # the run's last pair ends where this one starts
            self._held = HeldPair(deg, length, times[1], Span(times[0], times[2], w.where, w.newest))

    def _weight(self, span_m: float | None) -> float:
        return min(1.0, (span_m or 0.0) / self.p.reference_span_m)

    def _step_along(self, w: WindowResult, extra: dict[str, float]) -> None:
        """The speed CUSUM's sample: how much longer the window's news (its steps no earlier sample
        took: its newest, and those since the last sample's end where that is in this window) is on
        the GPS than the camera's metric steps times the learned scale reference, metres. Summed, these
        are the GPS track's length less the camera's, each metre counted once: GPS error along
        contiguous steps telescopes (a run adds its last fix's error less its first's), where a
        velocity spoof of x adds (x - 1) x distance for as long as it lasts. Steps of windows not
        judged for speed (a stop, a short first step) join the next judged window's sample, so a run
        goes on through them.

        A GPS latency error of dt puts each fix speed x dt along the track: over a stretch that
        telescopes to dt x (the speed at its end less the speed at its start), a transient at every
        stop. So a sample is closed at steady speed only (its last step's speed within
        `max_speed_change` of the step's before; the rest waits for the next window), where the
        stretch through a stop ends at the speed it started at; or at once when it departs by more
        than its allowance (a jump at a corner is not kept waiting), or when it fills the window.

        The allowance has a part for each kind of error (`docs/beyond.md`, Speed): a fraction of the
        camera's length (VO's scale noise, the reference's own error), a speed times the duration (the
        GPS error's slow wander), a length once per run (its first fix's error is fresh), and the
        latency error's bound times the speed change from the stretch's start to its end."""
        ref, steps = self.speed.current(), w.speed_steps
        if ref is None or steps is None:
            return
        times, (last, v0) = steps.time_s, self._speed_run
        run = last is not None and times[0] <= last < times[-1] and last in times
        first = times.index(last) if run else len(times) - 2
        gps_m, vo_m = sum(steps.gps_m[first:]), sum(steps.vo_m[first:]) * math.exp(ref)
        p, v = self.p, _speed(steps, len(times) - 2)
        allowance = self._speed_cusum.allowance * vo_m + p.speed_allowance_mps * (times[-1] - times[first])
        if not run:
            allowance += p.speed_allowance_run_m
        else:
            allowance += p.speed_allowance_latency_s * abs(v - v0)
        before = _speed(steps, len(times) - 3)
        steady = v > 0 and before > 0 and abs(math.log(v / before)) <= p.max_speed_change
        if not (steady or abs(gps_m - vo_m) > allowance or first == 0):
            return  # the speed is changing: the stretch goes on in the next window
        self._speed_run = (times[-1], v)
        x, start, prev = gps_m - vo_m, times[first], self._speed_prev if run else None
        self._speed_prev = (x, allowance, start)
        if prev is not None:  # the mean of this stretch and the one before it in the run
            x, allowance, start = (x + prev[0]) / 2, (allowance + prev[1]) / 2, prev[2]
        span = Span(start, times[-1], w.where, w.newest)
        extra["speed_cusum"] = self._speed_cusum.update(x, span, allowance)

    def _departure(
        self, ref: Reference, name: str, w: WindowResult, x: float, track_m: float = 0.0, learn: bool = True
    ) -> float | None:
        """x less its reference, or None while too few windows have been seen to tell."""
        dev, final = ref.departure(self._t0 or 0.0, w.center_time_s, x, track_m, learn)
        if final and ref.value is not None:
            self.just_learned[name] = ref.value
        return dev

    def _end_of_trust(self, since_first_s: float) -> None:
        """Once, when the trusted period is over: why a reference in use could not be learned in it
        (learning goes on, from the provisional median, until it has enough windows)."""
        if self._trusted_over or since_first_s <= self.p.learn_s:
            return
        self._trusted_over = True
        need, span = self.p.learn_min_windows, MIN_WEIGHT * self.p.reference_span_m
        for name, ref, use, track in (
            ("course_offset_deg", self.course, self._use_course, "straight, steady"),
            ("speed_log_scale", self.speed, self._use_speed, "level"),
        ):
            # (speed waits quietly for windows flown as fast at both ends once it has enough windows)
            if use and ref.value is None and not (ref is self.speed and ref.samples >= need):
                self.not_learned[name] = (
                    f"{ref.samples} of the {need} windows needed had {span:.0f} m of {track} track in "
                    f"the first {self.p.learn_s:.0f} s"
                )
                if ref is self.course and ref.samples >= need:  # what it waits for is the distance
                    self.not_learned[name] = (
                        f"{self._course_m:.0f} of the {self.p.learn_course_m:.0f} m of straight, steady "
                        f"track needed in the first {self.p.learn_s:.0f} s"
                    )


def _carry(extra: dict[str, float], name: str, cusum: Cusum) -> None:
    """The CUSUM's value on this window. A window that cannot judge course or speed (a turn, a slope)
    leaves the sum as it was and carries it: evidence already accumulated stays flagged until windows
    that can judge bring it back down, so a declaration is not cleared by a survey's turns."""
    if cusum.value > 0:
        extra.setdefault(name, cusum.value)


def _even(w: WindowResult) -> bool:
    """Whether the camera flies as fast at the window's end as at its start (`max_speed_change`): a
    GPS latency error of dt moves the window's GPS ends along the track by their speeds x dt, so its
    chord's scale is off by dt x their difference over the chord (1-2.6 % on the campaign's clean
    flights with stops and 0.1-0.2 s of latency error, learned from every window)."""
    steps = w.speed_steps
    if steps is None:
        return False
    first, last = _speed(steps, 0), _speed(steps, len(steps.vo_m) - 1)
    return first > 0 and last > 0 and abs(math.log(last / first)) <= MAX_END_SPEED_CHANGE


def _speed(steps: SpeedSteps, i: int) -> float:
    """The camera's speed over step i of the window (into keyframe i + 1), m/s; 0 where undefined."""
    dt = steps.time_s[i + 1] - steps.time_s[i] if i >= 0 else 0.0
    return steps.vo_m[i] / dt if dt > 0 else 0.0


def median(values: list[float], angle: bool = False) -> float:
    """The median; of angles (degrees), taken relative to the first so that +-180 does not split them."""
    if not angle:
        return statistics.median(values)
    first = values[0]
    return _wrap(first + statistics.median(_wrap(v - first) for v in values))


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0
