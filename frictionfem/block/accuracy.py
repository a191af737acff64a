"""How fine a block run steps by default: ``solver.accuracy`` and the rule behind ``"converged"``.

``solver.accuracy = "converged"`` (the default) gives μ_M converged in the time step, judged in
distribution: ensembles of perturbed runs against a reference with every step at most dt_front/2
(docs/results/speed_accuracy.md, "Converged by default").  What that takes depends on the element
size e (in units of the length unit, the reference height H), so the rule is one table:

=====================  ==========================================  ===========================
element size e         time step                                   mesh
=====================  ==========================================  ===========================
e > 0.075 (H/10)       adaptive, no cap                            as given
0.0375 < e <= 0.075    adaptive, Δt <= 0.03 (H/20)                 as given
e <= 0.0375 (H/40)     adaptive, Δt <= 5 dt_front                  graded in height, unless
                                                                   ``mesh.z_growth`` is given
=====================  ==========================================  ===========================

The rows were measured at e = 0.1, 0.05 and 0.025; sizes in between take the row they fall in,
finer meshes the last row (not measured).  The graded mesh keeps the elements at e along x and in a
base layer of ``max(0.2, h + rod_band)`` (eight rows at H/40), then grows each row by 1.3 up to 8 e.
Keys given explicitly win: ``solver.front_steps`` replaces the rule's cap, ``mesh.z_growth`` its mesh,
and ``solver.dt_max`` and ``solver.resolve_fronts`` cap the step further.

``solver.accuracy = "survey"`` is the adaptive controller alone on the mesh as given: 4–10× fewer
steps, for exploring.  Its measured bias (:data:`SURVEY_BIAS`) is printed with its results.

:func:`resolve` turns a validated config into the effective one the operators and the stepper see;
:func:`describe` is the line a run prints about it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ACCURACIES", "GRADING", "RULE", "SURVEY_BIAS", "Rule", "rule_for", "resolve", "describe", "record",
           "survey_bias"]

ACCURACIES = ("converged", "survey")
#: the graded mesh of the finest row (mesh.z_fine is max(0.2, h + rod_band))
GRADING = {"z_growth": 1.3, "z_fine": 0.2, "max_aspect": 8.0}


@dataclass(frozen=True)
class Rule:
    """One row of the rule: element sizes above ``e_above`` (and up to the previous row's)."""
    e_above: float
    label: str
    dt_cap: float | None = None        # a cap in time units, or
    front_steps: float | None = None   # a cap in dt_front
    graded: bool = False


#: the rule, coarsest first; a config takes the first row with element_size > e_above
RULE = (
    Rule(0.075, "H/10 row: adaptive steps, no cap"),
    Rule(0.0375, "H/20 row: adaptive steps, dt <= 0.03", dt_cap=0.03),
    Rule(0.0, "H/40 row: adaptive steps, dt <= 5 dt_front, mesh graded in height", front_steps=5.0, graded=True),
)

#: the measured bias of "survey" against the converged reference, L/H = 4, P_ext = 0.006:
#: (element size, first cycle, later cycles pooled), in per cent
SURVEY_BIAS = (
    (0.1, "-0.9 %", "+0.6 %"),
    (0.05, "-3.0 %", "+3.7 %"),
    (0.025, "+3.3 %", "-0.6 %"),
)


def rule_for(element_size: float) -> Rule:
    """The row of :data:`RULE` for an element size."""
    for r in RULE:
        if element_size > r.e_above:
            return r
    return RULE[-1]


def resolve(cfg):
    """The effective config of a run (idempotent: resolving it again changes nothing): ``mesh.z_growth`` filled in (a number), ``solver.front_steps``
    set by the rule under ``"converged"`` (None: no cap), the step capped by the rule.  A config without those keys
    (the 3D block has no graded mesh) is handled too.  Pure: ``cfg`` is not changed."""
    s = cfg.solver
    acc = getattr(s, "accuracy", "converged")
    if getattr(s, "integrator", "implicit") != "implicit":
        acc = "survey"                  # the explicit scheme's step is set by stability alone
    graded_key = hasattr(cfg, "mesh") and hasattr(cfg.mesh, "z_growth")
    changes = {}
    fs, zg = s.front_steps, cfg.mesh.z_growth if graded_key else 1.0
    if acc == "converged":
        r = rule_for(cfg.mesh.element_size)
        if r.dt_cap is not None and r.dt_cap < s.dt_max:
            changes["solver.dt_max"] = r.dt_cap
            if not s.dt_min < r.dt_cap:
                changes["solver.dt_min"] = 0.5 * r.dt_cap
        if fs is None and r.front_steps is not None:
            fs = r.front_steps
        if graded_key and zg is None and r.graded:
            g = cfg.geometry
            z_fine = max(GRADING["z_fine"], g.h + g.rod_band)
            if z_fine < g.H:
                zg = GRADING["z_growth"]
                changes["mesh.z_fine"] = z_fine
                changes["mesh.max_aspect"] = GRADING["max_aspect"]
    if fs is not None:
        changes["solver.front_steps"] = fs
    if graded_key:
        changes["mesh.z_growth"] = 1.0 if zg is None else zg
    return cfg.replace(**changes)


def describe(cfg, eff) -> str:
    """What a run prints about its accuracy setting: the setting, the rule's row and what it set."""
    s, e = cfg.solver, eff.solver
    acc = getattr(s, "accuracy", "converged")
    parts = []
    if e.front_steps is not None:
        parts.append(f"dt <= {e.front_steps:g} dt_front")
    if e.dt_max < 2.0 or s.dt_max != e.dt_max:
        parts.append(f"dt <= {e.dt_max:g}")
    if e.resolve_fronts:
        parts.append("dt <= dt_front (solver.resolve_fronts)")
    if not e.adaptive:
        parts.append("fixed steps")
    if getattr(eff.mesh, "z_growth", 1.0) > 1.0:
        m = eff.mesh
        parts.append(f"mesh graded in height (z_growth {m.z_growth:g}, z_fine {m.z_fine:g}, max_aspect {m.max_aspect:g})")
    what = "; ".join(parts) if parts else "adaptive steps, no cap"
    if acc == "converged":
        row = rule_for(cfg.mesh.element_size).label.split(":")[0]
        return (f"accuracy: converged ({row} of the rule for element size {cfg.mesh.element_size:g}): {what}; "
                "solver.accuracy = \"survey\" for quick exploring")
    return f"accuracy: survey: {what}; " + survey_bias(cfg.mesh.element_size)


def survey_bias(element_size: float) -> str:
    """The measured bias of ``"survey"`` at the nearest measured element size, as a sentence."""
    e, first, later = min(SURVEY_BIAS, key=lambda b: abs(b[0] - element_size))
    return (f"measured bias against converged runs at element size {e:g} (L/H = 4, P_ext = 0.006): "
            f"first cycle {first}, later cycles {later} (docs/results/speed_accuracy.md)")


def record(cfg, eff) -> dict:
    """``summary["accuracy"]``: the setting, the line of :func:`describe` and the effective step caps
    and mesh grading."""
    out = {"setting": getattr(cfg.solver, "accuracy", "converged"), "text": describe(cfg, eff),
           "element_size": cfg.mesh.element_size,
           "dt_max": eff.solver.dt_max, "front_steps": eff.solver.front_steps,
           "resolve_fronts": eff.solver.resolve_fronts}
    if hasattr(eff.mesh, "z_growth"):
        out.update({"z_growth": eff.mesh.z_growth, "z_fine": eff.mesh.z_fine, "max_aspect": eff.mesh.max_aspect})
    return out
