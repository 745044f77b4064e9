"""The optimisation methods of the kernel study and their names (``dcs:2.5``, ``gnc-tls``, ``screened``, …).

:func:`rsm_graph.study.solve.solve` runs a :class:`Method`; this module only says which methods exist and
parses their names, so command lines and configuration can be checked without building a graph.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..backend import noise
from ..errors import UsageError

GNC_LOSSES = {"gnc-tls": "TLS", "gnc-gm": "GM"}
ALIASES = {"l2": "none", "gm": "geman_mcclure", "geman-mcclure": "geman_mcclure"}


@dataclass(frozen=True)
class Method:
    """One way of optimising a graph with outliers. ``label`` is what tables and JSON call it."""
    label: str
    kernel: str = "none"          # mEstimator on loop closures (noise.KERNELS)
    constant: float | None = None  # kernel constant in whitened units (None: noise.KERNEL_DEFAULTS)
    gnc: str | None = None        # "TLS" | "GM": GncLMOptimizer, odometry + prior as known inliers
    screened: bool = False        # support pre-screen → robust stage → gated L2 refinement
    verified: bool = False        # our method: folded chains, χ² gates, group check (study.verify)
    auto_threshold: bool = False  # GNC: inlier threshold from the graph's own residuals (gnc-tls-auto)


def parse_method(text: str) -> Method:
    """``dcs``, ``dcs:2.5``, ``gnc-tls``, ``gnc-gm``, ``screened`` (GM stage), ``screened-dcs``,
    ``screened-gnc-tls`` (GNC-TLS as the first robust stage), …"""
    name, _, const = text.strip().lower().partition(":")
    if name in ("gnc-tls-auto", "gnc-gm-auto"):
        if const:
            raise ValueError(f"method {text!r}: the automatic threshold takes no constant")
        return Method(text.strip(), gnc=GNC_LOSSES[name[:-5]], auto_threshold=True)
    if name == "verified":
        if const:
            raise ValueError(f"method {text!r}: 'verified' takes no constant")
        return Method(text.strip(), kernel="cauchy", verified=True)
    constant = None
    if const:
        try:
            constant = float(const)
        except ValueError:
            raise UsageError(f"method {text!r}: kernel constant {const!r} is not a number") from None
        if not constant > 0:
            raise UsageError(f"method {text!r}: kernel constant must be > 0")
    screened = name.startswith("screened")
    base = name[len("screened"):].lstrip("-") if screened else name
    if screened and not base:
        base = "geman_mcclure"
    base = ALIASES.get(base, base)
    if base in GNC_LOSSES:
        # screened-gnc-*: GNC is the first robust stage, Geman-McClure the second
        return Method(text.strip(), kernel="geman_mcclure" if screened else "none", gnc=GNC_LOSSES[base],
                      constant=constant, screened=screened)
    if base not in noise.KERNELS:
        valid = ", ".join(sorted(set(noise.KERNELS) | set(ALIASES) | set(GNC_LOSSES)))
        raise UsageError(f"unknown method {text!r}; valid: {valid}, and screened[-KERNEL] (our method)")
    return Method(text.strip(), kernel=base, constant=constant, screened=screened)
