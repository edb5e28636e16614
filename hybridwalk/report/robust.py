"""The report's section on the parameter box: ``OUT/<model>/robust.json`` (``hybridwalk robust``),
re-checked, then rendered (stage 8).

:func:`recheck_robust` re-derives what the record claims that is cheap to redo, from the model in
use and the parameter-box file the record names, with the code of
:mod:`hybridwalk.per_mode.robust`, and refuses the file at the first disagreement
(:class:`hybridwalk.report.certdata.VerdictMismatch`, exit status 1, naming the entry; a record
not shaped as ``hybridwalk robust`` writes it is a :class:`~hybridwalk.report.certdata.CertificateError`,
exit status 2):

* the model digest, the box (every interval of every mode, ``parameters``) and, per gain set and
  mode, the gains' shape; the given gains must be the certificate's (``certified_gains``);
* condition (b) at the corner (N_lo, D_lo, V_hi): gamma_0 per joint, exactly in rationals, and
  its verdict (certified iff every gamma_0 > 0);
* condition (a) per joint box: lambda_min(T) at the corner (P_lo, V_lo) (certified lower bound)
  and the verdict against the stored alpha (certified iff lambda_min(T) > alpha upper);
* the theorem's verdict from the conditions' verdicts (:func:`hybridwalk.per_mode.modes.theorem_of`).

Not redone: alpha's branch and bound over joint box x parameter box and condition (a')'s (their
bounds are taken from the record, as the certificate's alpha is; ``hybridwalk robust`` recomputes
them, about 20 s for COMAN).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hybridwalk.model.chain import Model
from hybridwalk.model.parameter_box import load_parameter_box, mode_box
from hybridwalk.per_mode.modes import theorem_of
from hybridwalk.per_mode.robust import GAMMA_CORNER, T_CORNER, gamma_0_exact
from hybridwalk.per_mode.theorems import stiffness_matrix
from hybridwalk.bounds.exact import certified_min_eigenvalue
from hybridwalk.report.certdata import CertificateError, JsonPath, refusal
from hybridwalk.report.markup import Block, fmt

__all__ = ["recheck_robust", "robust_blocks", "GAIN_SETS"]

#: The gain sets of a robust.json record: where each is, and how the report names it.
GAIN_SETS = {"given_gains": "the certified gains", "robust_synthesis": "the robust gains of `hybridwalk robust --tune`"}
_REL = 1e-9


def _modes(record: dict[str, Any], key: str) -> dict[str, Any]:
    return record["given_gains"] if key == "given_gains" else record["robust_synthesis"]["modes"]


def _vector(x: Any, n: int, path: JsonPath) -> np.ndarray:
    v = np.asarray(x, float) if isinstance(x, list) and all(isinstance(e, (int, float)) for e in x) else None
    if v is None or v.shape != (n,) or not np.all(np.isfinite(v)):
        raise refusal(path, str(x)[:60], f"{n} finite numbers")
    return v


def recheck_robust(record: dict[str, Any], model: Model, *, certified_gains: dict[str, Any] | None = None) -> int:
    """Re-check ``record`` against ``model`` (module docstring); returns the entries checked.
    ``certified_gains`` (mode -> {K1, K2, K3}, certificate.json's): the record's given gains must
    be those, so that the section is about the gains the report certifies."""
    try:
        if record.get("format") != "hybridwalk-robust" or record.get("model_digest") != model.digest:
            raise refusal(("model_digest",), str(record.get("model_digest"))[:16], f"{model.digest[:16]} (the model in use)")
        boxed = load_parameter_box(record["parameter_box"], model) if record["parameter_box"] != model.source else model
        count = 0
        for key in GAIN_SETS:
            if key not in record:
                continue
            for name, m in _modes(record, key).items():
                base: JsonPath = (key, name) if key == "given_gains" else (key, "modes", name)
                box = mode_box(boxed, name)
                if m["parameters"] != box.to_record():
                    raise refusal(base + ("parameters",), "the stored box", f"the box of {record['parameter_box']}")
                n = box.nominal.n_drives
                K1, K2, K3 = (_vector(m["gains"][k], n, base + ("gains", k)) for k in ("K1", "K2", "K3"))
                if key == "given_gains" and certified_gains is not None and name in certified_gains:
                    for k in ("K1", "K2", "K3"):
                        if list(m["gains"][k]) != list(certified_gains[name][k]):
                            raise refusal(base + ("gains", k), str(m["gains"][k])[:40],
                                          f"{str(certified_gains[name][k])[:40]} (the certificate's gains)")
                g0 = gamma_0_exact(box.corner(**GAMMA_CORNER), K2, K3)
                stored = _vector(m["condition_b"]["gamma_0"], len(g0), base + ("condition_b", "gamma_0"))
                if not np.allclose(stored, [float(x) for x in g0], rtol=_REL, atol=0):
                    raise refusal(base + ("condition_b", "gamma_0"), str(stored.tolist())[:60],
                                  f"{[float(x) for x in g0]} (exact, at N_lo, D_lo, V_hi)")
                b = "certified" if min(g0) > 0 else "refuted"
                if m["condition_b"]["verdict"] != b:
                    raise refusal(base + ("condition_b", "verdict"), m["condition_b"]["verdict"], b)
                lam = certified_min_eigenvalue(stiffness_matrix(box.corner(**T_CORNER), K1))
                for joints, r in m["boxes"].items():
                    at = base + ("boxes", joints)
                    a = r["condition_a"]
                    if not abs(a["lambda_min_T"] - lam) <= _REL * lam:
                        raise refusal(at + ("condition_a", "lambda_min_T"), fmt(a["lambda_min_T"]), f"{lam:.12g} (at P_lo, V_lo)")
                    if (a["verdict"] == "certified") != (lam > r["alpha"]["upper"]):
                        raise refusal(at + ("condition_a", "verdict"), a["verdict"],
                                      f"lambda_min(T) {lam:.9g} against alpha upper {r['alpha']['upper']:.9g}")
                    verdict = theorem_of(a["verdict"], r["condition_a_prime"]["verdict"], b).verdict
                    if r["theorem"]["verdict"] != verdict:
                        raise refusal(at + ("theorem", "verdict"), r["theorem"]["verdict"], verdict)
                    count += 1
        return count
    except (KeyError, TypeError, AttributeError, IndexError) as exc:
        raise CertificateError(f"robust.json: not a record `hybridwalk robust` wrote ({type(exc).__name__}: "
                               f"{str(exc)[:60]})") from None


def robust_blocks(record: dict[str, Any]) -> list[Block]:
    """The section: what the box is, then per gain set a table of the verdicts over it."""
    b = [Block("h2", "Over the parameter box"),
         Block("p", f"`hybridwalk robust --parameter-box {record['parameter_box']}` (robust.json, re-checked: the box, "
                    "condition (b) exactly at the corner (N_lo, D_lo, V_hi), lambda_min(T) at (P_lo, V_lo) against "
                    "alpha, the theorem's verdict; alpha and (a') over joint box x parameter box as stored). Each "
                    "verdict holds for every parameter in the box, with the gains fixed: Theorems 1 and 2 per mode, "
                    "regulation to a fixed posture; 'refuted' means a point of the box violates the condition (the "
                    "theorem then says nothing there, which is not instability).")]
    for key, label in GAIN_SETS.items():
        if key not in record:
            continue
        rows = [["mode", "box", "(b) min gamma_0", "alpha upper (attained)", "lambda_min(T) worst", "(a)", "(a')",
                 "theorem"]]
        for name, m in _modes(record, key).items():
            g0 = min(m["condition_b"]["gamma_0"])
            for joints, r in m["boxes"].items():
                a = r["condition_a"]
                rows.append([name, joints, f"{fmt(g0, 4)} ({m['condition_b']['verdict']})",
                             f"{fmt(r['alpha']['upper'])} ({fmt(r['alpha']['sampled_lower'])})",
                             fmt(a["lambda_min_T"]), a["verdict"], r["condition_a_prime"]["verdict"],
                             r["theorem"]["verdict"]])
        gains = "; ".join(f"{n}: K1 {fmt(m['gains']['K1'][0], 4)}, K2 {fmt(m['gains']['K2'][0], 4)}, "
                          f"K3 {fmt(m['gains']['K3'][0], 4)}" for n, m in _modes(record, key).items())
        b += [Block("p", f"With {label} ({gains}):"), Block("table", rows)]
    if "robust_synthesis" in record:
        t = record["robust_synthesis"]["tuning"]
        b.append(Block("p", "The robust gains' decay rate at the nominal parameters: "
                            + ", ".join(f"{n} {fmt(v['decay_rate'], 4)} 1/s" for n, v in t.items())
                            + " (the synthesis maximises it under the worst-case constraints of the box)."))
    return b
