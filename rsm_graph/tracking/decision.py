"""Choosing among candidate alignments with the scans' evidence *and* the motion prior.

The tracker matches each scan from several initial guesses (odometry, constant velocity, ...) and gets one
candidate alignment per guess. The best inlier ratio alone is no rule: a large body passing close beside
the robot can fill its view and give a wrong alignment the better ratio, metres away from where wheel
odometry, right at that moment, says the robot is. The rule here weighs both:

* the **motion prior** is the odometry's prediction p with covariance Σ_o (the odometry noise model of
  :mod:`rsm_graph.backend.odometry` for the increment since the previous scan); where scans are less
  than a second apart, the odometry increment must itself agree with the constant-velocity prediction
  (:func:`odometry_plausible`), else it is no prior (frozen-then-jumping wheel odometry) unless a
  strong candidate consistent with it corroborates it (:func:`corroborated`);
* a candidate m with covariance C (the matcher's, as the edge policy passes it on) is **consistent** with
  the prior when its innovation ν = Log(p⁻¹ m) passes the χ² gate νᵀ(Σ_o + C)⁻¹ν ≤ χ²₃(P);
* the best consistent candidate (highest inlier ratio) is taken, unless an inconsistent candidate has
  **strong, unambiguous** scan evidence against the prior: an inlier ratio of at least
  ``override_inlier_ratio`` where no consistent candidate reaches it (a consistent optimum that strong
  means the scans fit the odometry's prediction too, and a better-fitting one elsewhere is the
  matcher's ambiguity, not evidence of an odometry error), better than every consistent one by more
  than ``ambiguity_margin``, and no second local optimum elsewhere
  (another candidate farther than the matcher's ``auto_max_correction``) within ``ambiguity_margin`` of
  its ratio. That is the case of an
  odometry glitch (mit-csail's 70° jump at 337.8 s): the scans overrule the odometry;
* when no candidate is consistent and none is strong and unambiguous, **no** match is taken: the
  odometry increment stands (an odometry edge, not a jump);
* odometry **seconded** by the constant-velocity prediction (the two agree within the χ² gate) is not
  overruled: a glitch of the odometry shows as its disagreement with the robot's recent motion, and
  odometry and constant velocity wrong alike is far less likely than one wrong match;
* consistency is also asked over the **span** of scans the odometry has been followed since the last
  keyframe (or since the last scan placed against its odometry step), with the noise model of that
  longer increment: matches that each fall a little short of the odometry (a group walking ahead down a
  corridor holds the scans still) pass every step's gate and fail the span's. Such a candidate cannot
  overrule the odometry: a glitch shows in one step, and this one fits the step. Nor can, at the next
  scan, a candidate that fits the step from the refused one (``refused``: its prediction by this step's
  odometry): its departure from the odometry is the one refused at the last scan, not this step's error.

Without odometry there is no prior and the best inlier ratio wins, as before.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .. import se2


@dataclass(frozen=True)
class MotionPriorConfig:
    enabled: bool = field(default=True, metadata=dict(
        help="weigh every candidate alignment against the odometry's prediction (off: the best inlier "
             "ratio wins)"))
    gate_probability: float = field(default=0.999, metadata=dict(
        min=0.5, max=0.999999, help="χ² (3 dof) probability of the gate on a candidate's innovation"))
    override_inlier_ratio: float = field(default=0.6, metadata=dict(
        min=0.0, max=1.0, help="inlier ratio a match contradicting the odometry needs to overrule it"))
    span_gate: bool = field(default=False, metadata=dict(
        help="also gate every candidate against the odometry over the span it has been followed since the "
             "last keyframe, under the noise model of every increment of the span (catches matches creeping "
             "short of the odometry; off: where the odometry's errors are heavier-tailed than its model it "
             "refuses right matches)"))
    seconded: bool = field(default=False, metadata=dict(
        help="odometry agreeing with the constant-velocity prediction is never overruled (off: FR079's "
             "odometry and constant velocity are wrong together where the scans are right)"))
    ambiguity_margin: float = field(default=0.05, metadata=dict(
        min=0.0, max=1.0, help="a second optimum within this inlier ratio of the best makes the scans "
                               "ambiguous"))


@dataclass(frozen=True, eq=False)
class Candidate:
    pose: np.ndarray        # kf_T_scan (x, y, θ)
    covariance: np.ndarray | None  # the edge policy's covariance; None when the policy dropped the match
    inlier_ratio: float

    @property
    def kept(self) -> bool:
        return self.covariance is not None


@dataclass(frozen=True)
class Choice:
    index: int | None   # the candidate taken; None: none (the odometry increment stands)
    reason: str         # no prior | consistent | overruled | prior | none kept
    chi2: float         # the taken (or, for "prior", the best) candidate's innovation χ²


@functools.lru_cache(maxsize=None)
def gate(probability: float) -> float:
    """The χ²(3) gate at ``probability`` (cached: it is asked for twice per scan)."""
    from .. import chi2

    return chi2.upper_quantile(1.0 - probability, 3)


def innovation_chi2(pose, covariance, prior, prior_covariance) -> float:
    """νᵀ(Σ_o + C)⁻¹ν with ν = Log(prior⁻¹ ∘ pose); inf when the summed covariance is singular."""
    from .. import chi2

    s = np.asarray(covariance, float) + np.asarray(prior_covariance, float)
    try:
        return chi2.mahalanobis2(np.asarray(prior, float), np.asarray(pose, float), s)
    except np.linalg.LinAlgError:
        return float("inf")


def odometry_plausible(step, step_covariance, cv_step, cv_covariance, config: MotionPriorConfig = MotionPriorConfig()) -> bool:
    """Whether the odometry increment since the previous scan agrees with the constant-velocity prediction
    of the same interval (both under the odometry noise model) within the χ² gate. Wheel odometry that
    freezes and then catches up in one step, or jumps by tens of degrees between two scans 0.2 s apart,
    fails it: such a step is no prior to hold the scans to."""
    return innovation_chi2(step, step_covariance, cv_step, cv_covariance) <= gate(config.gate_probability)


def corroborated(candidates, prior, prior_covariance, config: MotionPriorConfig = MotionPriorConfig()) -> bool:
    """Whether the scans back an odometry prediction the constant-velocity check doubts: some kept
    candidate passes the χ² gate against it with a strong inlier ratio (``override_inlier_ratio``). A
    robot that really reverses its turn between two scans has odometry and scans agreeing against the
    constant-velocity prediction; an odometry glitch has no strong match where it points."""
    thr = gate(config.gate_probability)
    return any(c.kept and c.inlier_ratio >= config.override_inlier_ratio and
               innovation_chi2(c.pose, c.covariance, prior, prior_covariance) <= thr for c in candidates)


def _separate(a: Candidate, b: Candidate, same_place) -> bool:
    """Whether two candidates are different optima: farther apart than ``same_place`` (metres, radians),
    the distance within which the matcher ends in the same place (``matcher.auto_max_correction``). Their
    covariances are no measure of that: two matches 1° apart may each be confident to 0.1°."""
    d = se2.between(a.pose, b.pose)
    return bool(np.hypot(d[0], d[1]) > same_place[0] or abs(d[2]) > same_place[1])


def choose(candidates, prior=None, prior_covariance=None,
           config: MotionPriorConfig = MotionPriorConfig(), same_place=(0.3, 0.1), span=None,
           seconded: bool = False, refused=None) -> Choice:
    """Which candidate alignment to take (see the module docstring); ``same_place`` (metres, radians):
    candidates closer than that are one optimum; ``span``: (prediction, covariance) of the odometry over
    the span it has been followed (None: the step's prior alone); ``seconded``: the prior agrees with the
    constant-velocity prediction of the same interval, so that no candidate overrules it; ``refused``: where
    the last scan's best match, refused by the span gate alone, puts this scan (None: there was none)."""
    kept = [k for k, c in enumerate(candidates) if c.kept]
    if not kept:
        return Choice(None, "none kept", float("nan"))
    best = max(kept, key=lambda k: candidates[k].inlier_ratio)
    if prior is None or prior_covariance is None or not config.enabled:
        return Choice(best, "no prior", float("nan"))
    thr = gate(config.gate_probability)
    span = span if config.span_gate else None
    seconded = seconded and config.seconded
    chi2 = {k: innovation_chi2(candidates[k].pose, candidates[k].covariance, prior, prior_covariance) for k in kept}
    spanned = {k: 0.0 for k in kept} if span is None or span[0] is None else {
        k: innovation_chi2(candidates[k].pose, candidates[k].covariance, span[0], span[1]) for k in kept}
    consistent = [k for k in kept if chi2[k] <= thr and spanned[k] <= thr]
    if best in consistent:
        return Choice(best, "consistent", chi2[best])
    if consistent:
        a = max(consistent, key=lambda k: candidates[k].inlier_ratio)
        if candidates[a].inlier_ratio >= config.override_inlier_ratio:
            # the scans also fit the odometry's prediction strongly: they do not contradict it
            return Choice(a, "consistent", chi2[a])
    b = candidates[best]
    # an odometry glitch is a step: a match that fits this step's odometry and departs from the span's
    # is the scans creeping away from it, no evidence against the odometry
    if seconded and span is not None and span[0] is not None:
        # seconded only where the span so far followed the odometry (its prediction agrees with the step's)
        seconded = innovation_chi2(prior, np.zeros((3, 3)), span[0], span[1] + prior_covariance) <= thr
    strong = b.inlier_ratio >= config.override_inlier_ratio and chi2[best] > thr and not seconded
    if strong and span is not None and refused is not None:
        strong = innovation_chi2(b.pose, b.covariance, refused, prior_covariance) > thr
    clear = all(b.inlier_ratio - candidates[k].inlier_ratio > config.ambiguity_margin for k in consistent)
    rivals = [k for k in kept if k != best and k not in consistent and
              candidates[k].inlier_ratio >= b.inlier_ratio - config.ambiguity_margin and
              _separate(b, candidates[k], same_place)]
    if strong and clear and not rivals:
        return Choice(best, "overruled", chi2[best])
    if consistent:
        a = max(consistent, key=lambda k: candidates[k].inlier_ratio)
        return Choice(a, "consistent", chi2[a])
    return Choice(None, "prior", chi2[best])
