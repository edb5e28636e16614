"""``hybridwalk report`` re-checks certificate.json before it renders it (issue 11, item 4).

Reading (:func:`load_certificate`; every refusal is one line naming the file, exit status 2 from
the CLI, nothing written):

* the file is at most :data:`MAX_CERTIFICATE_BYTES`, UTF-8 text, one JSON object with no key
  given twice, nested at most :data:`MAX_NESTING_DEPTH` levels;
* no NaN, Infinity or number that overflows a double (``1e400``) anywhere: JSON has none, Python's
  parser accepts them; the refusal names the JSON path (``modes.ds.matrices.T[0][1]``);
* it validates against the shipped JSON Schema (``hybridwalk/schemas/certificate.schema.json``,
  which fixes ``format`` and ``format_version``); the first violation is named (path and message);
* every matrix a check reads is rectangular and of the size the check needs.

Re-checking (:func:`recheck`; the first verdict or matrix that does not follow from the file's
own numbers is refused in one line, ``path: states <what>, the numbers give <what>``, exit status 1):

First the model and every matrix that depends on it (:mod:`hybridwalk.report.recompute`): the
model is rebuilt from ``model.data`` through the validating model loader (data it refuses: exit
status 2) and its digest must be ``model.digest``; from it and the stored gains, ``matrices.S``,
``T``, ``R``, gamma and gamma_0 per mode, the switched error dynamics (A and its spectrum, M, K,
R, x_eq, the rate input, per LDI box the box, A_center, B, C and ``w_interval``; also
``retune.modes`` with the compared gains), the resets G, the leg-swap symmetry and the
equilibrium-jump boxes with their reference box are recomputed and compared.
Then every verdict, on those matrices:

Per mode (``modes.<m>``, paper §III.B, docs/design.md §4-§5):

* ``margins.lambda_min_T.value`` is a certified lower bound of lambda_min(T) of
  ``matrices.T``: T - value I positive definite by exact rational LDL^T
  (:func:`hybridwalk.bounds.exact.is_positive_definite`), and not above numpy's eigvalsh;
* ``margins.lambda_min_sym_R.value`` likewise for sym(R) = (R + R^T)/2, and ``condition_b``
  (sym R > 0) is the verdict that value gives (:class:`hybridwalk.per_mode.theorems.Margins`);
* per box, ``condition_a`` (its verdict, margin and relative margin) is recomputed from that
  lambda_min(T) and the stored alpha bracket by :func:`hybridwalk.per_mode.modes.condition_a`;
  ``condition_a_prime``'s verdict follows its bounds (certified: lower >= c; refuted, not_found:
  the attained upper < c; margin = lower - c); the ``theorem`` record is recomputed from the three
  conditions by :func:`hybridwalk.per_mode.modes.theorem`;
* ``regulation.verdict`` is "numerical" exactly when ``final_error_max < tolerance``;
* ``paper.recovered``: condition (a) of Table II's lambda_min(T) against the stored alpha brackets.

Switched (``switched``, docs/design.md §7): every stored Lyapunov certificate whose verdict is
``certified`` or ``numerical`` (``common.linearisation``, ``common.gravity_ldi``,
``mode_wise.gravity_ldi[_walk_envelope].<m>``, ``dwell_time.uniform``, ``.ds_given_single_support.<m>``,
``.at_gait``, ``robust_dwell.<box>.at_gait`` and ``.ds_dwell``, and in ``retune``
``mode_wise.<m>`` and ``robust_dwell.joint_box.at_gait`` / ``.ds_dwell`` on ``retune.modes`` and
``retune.resets``) is re-checked on the stored system matrices (A, A_center, B, C, G) with its
stored P (P_nodes), multipliers, decay rate and dwell times by :mod:`hybridwalk.switched`'s
independent check (behind :func:`switched_check`): the float check for ``numerical``, the float
and exact ones (ball-arithmetic LDL^T, arb enclosures of exp(A T)) for ``certified``. The dual
certificate ``common.linearisation_dual`` (Z, W, the embeddings) is re-checked the same way by
the theorem of alternatives.

Not re-checked by ``report`` (each would need a search or a simulation, not a check):

* alpha's upper bound and the certified lower bound of (a') (with its witness refutations):
  branch-and-bound searches over the box (minutes; ``hybridwalk bound`` or ``certify`` redo them
  from the model, which the file now holds); only lower <= upper and the verdicts' arithmetic are
  checked;
* the simulated runs and what is read from them: the regulation runs (``final_error_max``), the
  gait's stays and its envelope (``switched.gait``, the retune's ``gait``; the walk-envelope LDI
  boxes and the jumps' reference box are checked to be the ones they give), and
  ``gait_comparison``, which reads the re-checked certificates against those stays;
* the equilibrium residuals of the per-mode records (``equilibrium``: a Newton solve on the
  model, whose result is only reported);
* that a dwell time or decay rate is the best one (bisections: only the stored certificate at the
  stored figure is checked) and every ``not_found`` (a search that found nothing);
* the tracking bounds (``tracking.per_mode``: peak-to-peak gains and invariant ellipsoids;
  ``tracking.switched``: their combination across switches with the jumps): the jump boxes
  themselves are recomputed, the bounds built from them are not.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from hybridwalk.bounds.alpha import AlphaBound, EigenCertificate
from hybridwalk.bounds.exact import is_positive_definite
from hybridwalk.verdicts import HOLDS
from hybridwalk.per_mode.modes import WALK_BOX, ConditionA, condition_a, theorem
from hybridwalk.report.recompute import recompute
from hybridwalk.report.certdata import (CERTIFICATE_FORMAT_VERSION, REL_TOL, CertificateError, JsonPath, VerdictMismatch, close, json_path,
                                        matrix_at, refusal, value_at, vector_at)

__all__ = ["load_json_record", "MAX_CERTIFICATE_BYTES", "MAX_NESTING_DEPTH", "CertificateError", "VerdictMismatch", "json_path",
           "load_certificate", "validate_certificate", "recheck", "switched_check", "LMI_CLAIMS"]

#: Bytes of a certificate.json (64 MiB; the COMAN certificate with its switched section is 1.6 MB),
#: checked before reading.
MAX_CERTIFICATE_BYTES = 64 << 20
#: Levels of nested objects and arrays (the certificate needs 9).
MAX_NESTING_DEPTH = 32
# ---------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class _NotFinite:
    """What the parser puts where the text has NaN, Infinity or a number beyond a double."""

    text: str


def _parse_float(text: str) -> float | _NotFinite:
    v = float(text)
    return v if math.isfinite(v) else _NotFinite(text)


def _parse_int(text: str) -> int | _NotFinite:
    if len(text.lstrip("-")) > 400:  # beyond any double; int() of a huge literal is slow
        return _NotFinite(text[:20] + "...")
    return int(text)


class _DuplicateKey(ValueError):
    pass


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(f"key {k!r} given twice")
        out[k] = v
    return out


def _first_bad(x: Any, path: JsonPath = (), depth: int = 0) -> tuple[JsonPath, str] | None:
    """The first non-finite number (document order) or too deep a nesting, with its path."""
    if isinstance(x, _NotFinite):
        return path, f"{x.text} is not a finite number (NaN and infinity are not allowed)"
    if isinstance(x, (dict, list)):
        if depth >= MAX_NESTING_DEPTH:
            return path, f"nested deeper than {MAX_NESTING_DEPTH} levels"
        items = x.items() if isinstance(x, dict) else enumerate(x)
        for k, v in items:
            bad = _first_bad(v, path + (k,), depth + 1)
            if bad:
                return bad
    return None


@lru_cache(maxsize=1)
def _validator():
    import jsonschema

    schema = json.loads(resources.files("hybridwalk").joinpath("schemas/certificate.schema.json").read_text("utf-8"))
    return jsonschema.Draft202012Validator(schema)


def validate_certificate(cert: Any) -> tuple[str, str] | None:
    """The first violation of the shipped JSON Schema as (JSON path, message), or None."""
    from jsonschema.exceptions import best_match

    error = best_match(_validator().iter_errors(cert))
    if error is None:
        return None
    return json_path(tuple(error.absolute_path)), error.message[:200]


def load_certificate(path: str | Path) -> dict[str, Any]:
    """certificate.json read safely and validated (module docstring), or :class:`CertificateError`."""
    path = Path(path)
    cert = load_json_record(path)
    if cert.get("format") != "hybridwalk-certificate" or cert.get("format_version") != CERTIFICATE_FORMAT_VERSION:
        raise CertificateError(f"{path}: format {cert.get('format')!r} version {cert.get('format_version')!r}; "
                               f"this hybridwalk reads 'hybridwalk-certificate' version {CERTIFICATE_FORMAT_VERSION}")
    violation = validate_certificate(cert)
    if violation:
        raise CertificateError(f"{path}: {violation[0]}: {violation[1]} (does not follow the certificate schema)")
    return cert


def load_json_record(path: str | Path) -> dict[str, Any]:
    """A JSON object that hybridwalk wrote (certificate.json, robust.json) read safely: at most
    MAX_CERTIFICATE_BYTES, UTF-8, no duplicate key, no NaN or infinity, finite numbers, bounded
    nesting; else :class:`CertificateError` naming the file."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_CERTIFICATE_BYTES:
            raise CertificateError(f"{path}: {size} bytes, more than the {MAX_CERTIFICATE_BYTES} a certificate may have")
        with path.open("rb") as f:
            data = f.read(MAX_CERTIFICATE_BYTES + 1)
    except OSError as exc:
        raise CertificateError(f"{path}: unreadable ({exc.strerror or exc})") from None
    if len(data) > MAX_CERTIFICATE_BYTES:
        raise CertificateError(f"{path}: more than the {MAX_CERTIFICATE_BYTES} bytes a certificate may have")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CertificateError(f"{path}: not UTF-8 text (byte {exc.start}); not a certificate") from None
    try:
        cert = json.loads(text, parse_float=_parse_float, parse_int=_parse_int, parse_constant=_NotFinite,
                          object_pairs_hook=_no_duplicates)
    except _DuplicateKey as exc:
        raise CertificateError(f"{path}: not a certificate: {exc}") from None
    except json.JSONDecodeError as exc:
        raise CertificateError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno}); "
                               f"truncated or not a certificate") from None
    except RecursionError:
        raise CertificateError(f"{path}: nested too deeply; not a certificate") from None
    if not isinstance(cert, dict):
        raise CertificateError(f"{path}: a JSON {type(cert).__name__} at the top, not a certificate object")
    bad = _first_bad(cert)
    if bad:
        raise CertificateError(f"{path}: {json_path(bad[0])}: {bad[1]}")
    return cert


# ------------------------------------------------------------------------------- per mode


def _search(cls, record: dict[str, Any], mode: str, box: str):
    """An :class:`AlphaBound` / :class:`EigenCertificate` from its record (to apply the library's rules)."""
    names = {f.name for f in fields(cls)}
    kw = {k: record[k] for k in cls.RECORD_KEYS if k in names}
    kw.update(model="", mode=mode, box=box, seconds=0.0, tol=record.get("tol", 0.0),
              box_bounds=np.asarray(record.get("box_bounds", [])), witness=np.asarray(record["witness"]))
    return cls(**kw)


def _lower_bound(M: np.ndarray, value: float, path: JsonPath, what: str) -> float:
    """``value`` checked as a certified lower bound of lambda_min(sym M); numpy's eigenvalue returned."""
    lam = float(np.linalg.eigvalsh((M + M.T) / 2).min())
    if value > lam + REL_TOL * max(abs(lam), 1.0) or not is_positive_definite(M, value):
        raise refusal(path, f"{value:.10g} as a certified lower bound of {what}",
                      f"{what} = {lam:.10g} (numpy eigvalsh; not proved by exact LDL^T)")
    return lam


def _condition_a(lam_T: float, alpha: AlphaBound, record: dict, path: JsonPath) -> ConditionA:
    a = condition_a(lam_T, alpha)
    if record["verdict"] != a.verdict:
        raise refusal(path + ("verdict",), record["verdict"],
                      f"{a.verdict} (lambda_min(T) {lam_T:.10g} against alpha in [{alpha.lower:.10g}, {alpha.upper:.10g}])")
    for key in ("margin", "relative_margin"):
        if not close(record[key], getattr(a, key)):
            raise refusal(path + (key,), f"{record[key]:.10g}", f"{getattr(a, key):.10g}")
    return a


def _condition_a_prime(record: dict, path: JsonPath, mode: str, box: str) -> EigenCertificate:
    ap = _search(EigenCertificate, record, mode, box)
    v, lo, up, c = ap.verdict, ap.lower, ap.upper, ap.c
    follows = {"certified": lo >= c, "refuted": up < c, "not_found": up < c, "budget_exhausted": lo < c}.get(v, False)
    if not follows:
        raise refusal(path + ("verdict",), v, f"min lambda_min in [{lo:.10g}, {up:.10g}] against c = {c:g}")
    if not close(ap.margin, lo - c):
        raise refusal(path + ("margin",), f"{ap.margin:.10g}", f"{lo - c:.10g}")
    return ap


def _alpha(record: dict, path: JsonPath, mode: str, box: str) -> AlphaBound:
    alpha = _search(AlphaBound, record, mode, box)
    if not 0 <= alpha.lower <= alpha.upper:
        raise refusal(path, f"alpha in [{alpha.lower:.10g}, {alpha.upper:.10g}]", "an empty bracket")
    return alpha


def _recheck_mode(cert: dict, name: str) -> int:
    """Every per-mode verdict of ``modes.<name>`` (module docstring); the number of claims checked."""
    base: JsonPath = ("modes", name)
    m = cert["modes"][name]
    n = m["n_joints"] + m["n_drives"]
    matrix_at(cert, base + ("matrices", "S"), (m["n_drives"], m["n_joints"]))
    T = matrix_at(cert, base + ("matrices", "T"), (n, n))
    R = matrix_at(cert, base + ("matrices", "R"), (n, n))
    margins = m["margins"]
    lam_T = margins["lambda_min_T"]["value"]
    _lower_bound(T, lam_T, base + ("margins", "lambda_min_T", "value"), "lambda_min(T)")
    lam_R = margins["lambda_min_sym_R"]["value"]
    _lower_bound(R, lam_R, base + ("margins", "lambda_min_sym_R", "value"), "lambda_min(sym R)")
    b = "certified" if lam_R > 0 else "not_found"
    if margins["condition_b"] != b:
        raise refusal(base + ("margins", "condition_b"), margins["condition_b"],
                      f"{b} (certified lower bound of lambda_min(sym R) {lam_R:.10g})")
    for box, r in m["boxes"].items():
        path = base + ("boxes", box)
        if (box == WALK_BOX) != ("box_bounds" in r):
            raise CertificateError(f"{json_path(path)}: box_bounds must be given exactly for the {WALK_BOX!r} box")
        alpha = _alpha(r["alpha"], path + ("alpha",), name, box)
        if box == WALK_BOX:
            region = matrix_at(cert, path + ("box_bounds",), (m["n_joints"], 2))
            for key, record in (("alpha", r["alpha"]), ("condition_a_prime", r["condition_a_prime"])):
                w = np.asarray(record["witness"], dtype=float)
                if w.shape != (m["n_joints"],) or np.any(w < region[:, 0]) or np.any(w > region[:, 1]):
                    raise refusal(path + (key, "witness"), "a witness outside the walk box", "a point of box_bounds")
        a = _condition_a(lam_T, alpha, r["condition_a"], path + ("condition_a",))
        ap = _condition_a_prime(r["condition_a_prime"], path + ("condition_a_prime",), name, box)
        want = theorem(a, ap, b).to_record()
        if r["theorem"] != want:
            raise refusal(path + ("theorem",), r["theorem"]["verdict"] + f" via {r['theorem']['via']}",
                          f"{want['verdict']} via {want['via']} (unmet {want['unmet']}) from (a) {a.verdict}, "
                          f"(a') {ap.verdict}, (b) {b}")
    reg = m["regulation"]
    want_reg = "numerical" if reg["final_error_max"] < reg["tolerance"] else "not_found"
    if reg["verdict"] != want_reg:
        raise refusal(base + ("regulation", "verdict"), reg["verdict"],
                      f"{want_reg} (final error {reg['final_error_max']:.3g} against tolerance {reg['tolerance']:.3g})")
    return 3 + 3 * len(m["boxes"]) + 1


def _recheck_paper(cert: dict) -> int:
    count = 0
    for key, r in cert["paper"]["recovered"].items():
        path: JsonPath = ("paper", "recovered", key)
        mode = r["mode"]
        if mode not in cert["modes"]:
            raise CertificateError(f"{json_path(path + ('mode',))}: no mode {mode!r} in modes")
        boxes = cert["modes"][mode]["boxes"]
        if set(r["condition_a"]) != set(boxes):
            raise CertificateError(f"{json_path(path + ('condition_a',))}: boxes {sorted(r['condition_a'])} "
                                   f"are not the mode's {sorted(boxes)}")
        for box in boxes:
            alpha = _search(AlphaBound, boxes[box]["alpha"], mode, box)
            _condition_a(r["lambda_min_T_table_ii"], alpha, r["condition_a"][box], path + ("condition_a", box))
            count += 1
        _condition_a_prime(r["condition_a_prime_limits"], path + ("condition_a_prime_limits",), mode, "limits")
        count += 1
        if (WALK_BOX in boxes) != ("condition_a_prime_walk" in r):
            raise CertificateError(f"{json_path(path)}: condition_a_prime_walk must be present exactly when the "
                                   f"mode has a {WALK_BOX!r} box")
        if WALK_BOX in boxes:
            _condition_a_prime(r["condition_a_prime_walk"], path + ("condition_a_prime_walk",), mode, WALK_BOX)
            count += 1
    return count


# ------------------------------------------------------------------------------- switched


def switched_check(A: dict[str, np.ndarray], resets: dict[tuple[str, str], np.ndarray],
                   uncertainty: dict[str, tuple[np.ndarray, np.ndarray]], certificate: dict[str, Any],
                   exact: bool, embeddings: dict[str, np.ndarray] | None = None) -> tuple[bool, str]:
    """The adapter to :mod:`hybridwalk.switched`'s independent checks (the one place that calls
    them, so a change of their signatures changes only this function): (passed, message).

    ``certificate`` holds plain arrays: a Lyapunov certificate (``P``; optional ``decay_rate``,
    ``dwell``, ``P_nodes``, ``multipliers``) checked by ``verify``, or a dual certificate (``Z``,
    ``W``; with ``embeddings``) checked by ``verify_infeasibility``; ``exact`` adds the exact check.
    """
    from hybridwalk.switched.check import verify
    from hybridwalk.switched.dual_check import verify_infeasibility
    from hybridwalk.switched.systems import SwitchedSystem

    system = SwitchedSystem({m: (X,) for m, X in A.items()}, resets, uncertainty, embeddings)
    if "Z" in certificate:
        dual = verify_infeasibility(system, certificate["Z"], certificate["W"], exact=exact)
        return dual.ok and (dual.exact is True or not exact), dual.message
    check = verify(
        system, certificate["P"], decay_rate=certificate.get("decay_rate") or 0.0, dwell=certificate.get("dwell"),
        P_nodes=certificate.get("P_nodes"), multipliers=certificate.get("multipliers"), exact=exact)
    return check.ok and (check.exact is True or not exact), check.message


#: The switched section's Lyapunov certificates: (path below ``switched``, which system: "nominal"
#: the linearisations with their resets, "joint_box" / "walk_envelope" the gravity LDI over that
#: box with the resets, "mode" one mode's LDI alone).
LMI_CLAIMS: tuple[tuple[JsonPath, str], ...] = (
    (("common", "linearisation"), "nominal"),
    (("common", "gravity_ldi"), "joint_box"),
    (("dwell_time", "uniform"), "nominal"),
    (("dwell_time", "at_gait"), "nominal"),
)

_LDI_KEY = {"joint_box": "ldi", "walk_envelope": "ldi_walk_envelope"}


def _switched_claims(sw: dict) -> Iterator[tuple[JsonPath, JsonPath, str, str | None]]:
    """(path below ``switched``, the section holding its modes and resets (``()`` or
    ``("retune",)``), system, mode for a one-mode LDI) of every stored Lyapunov certificate."""
    for path, system in LMI_CLAIMS:
        yield path, (), system, None
    for m in sw["dwell_time"].get("ds_given_single_support", {}):
        yield ("dwell_time", "ds_given_single_support", m), (), "nominal", None
    for key, box in (("gravity_ldi", "joint_box"), ("gravity_ldi_walk_envelope", "walk_envelope")):
        for m in sw["mode_wise"].get(key) or {}:
            yield ("mode_wise", key, m), (), box, m
    sections = [((), sw)] + ([(("retune",), sw["retune"])] if "retune" in sw else [])
    for base, section in sections:
        if base:
            for m in section["mode_wise"]:
                yield base + ("mode_wise", m), base, "joint_box", m
        for box in ("joint_box", "walk_envelope"):
            for which in ("at_gait", "ds_dwell"):
                if which in section["robust_dwell"].get(box, {}):
                    yield base + ("robust_dwell", box, which), base, box, None


def _mats(cert: dict, path: JsonPath, keys) -> dict:
    return {k: matrix_at(cert, path + (k,)) for k in keys}


def _section_system(cert: dict, base: JsonPath):
    """(A per mode, resets, the LDI reader (box, mode) -> (A_center, (B, C))) of ``base``'s modes."""
    sec = value_at(cert, base)
    A = {m: matrix_at(cert, base + ("modes", m, "A")) for m in sec["modes"]}
    resets = {}
    for key in sec["resets"]:
        i, _, j = key.partition("->")
        if i not in A or j not in A:
            raise CertificateError(f"{json_path(base + ('resets', key))}: not a transition between two modes")
        resets[(i, j)] = matrix_at(cert, base + ("resets", key, "G"), (A[j].shape[0], A[i].shape[0]))

    def ldi(box: str, m: str):
        p = base + ("modes", m, _LDI_KEY[box])
        return matrix_at(cert, p + ("A_center",)), (matrix_at(cert, p + ("B",)), matrix_at(cert, p + ("C",)))

    return A, resets, ldi


def _recheck_switched(cert: dict) -> int:
    sw = cert["switched"]
    top: JsonPath = ("switched",)
    systems = {(): _section_system(cert, top)}
    if "retune" in sw:
        systems[("retune",)] = _section_system(cert, top + ("retune",))
    A, resets, _ = systems[()]
    modes = list(A)

    count = 0
    for path, base, system, one in _switched_claims(sw):
        r = value_at(sw, path)
        if "P" not in r or r["verdict"] not in HOLDS:
            continue  # not a claim (not_found, implied, ...): nothing to check
        full = top + path
        A_sec, resets_sec, ldi = systems[base]
        if system == "nominal":
            As, G, unc = A_sec, resets_sec, {}
        else:
            parts = {m: ldi(system, m) for m in ([one] if one else A_sec)}
            As, unc = {m: p[0] for m, p in parts.items()}, {m: p[1] for m, p in parts.items()}
            G = {} if one else resets_sec
        c = {"P": {m: matrix_at(cert, full + ("P", m)) for m in r["P"]}, "decay_rate": r.get("decay_rate"),
             "dwell": r.get("dwell"),
             "multipliers": {k: vector_at(cert, full + ("multipliers", k)) for k in r.get("multipliers") or {}}}
        if r.get("P_nodes"):
            c["P_nodes"] = {m: tuple(matrix_at(cert, full + ("P_nodes", m, k)) for k in range(len(v)))
                            for m, v in r["P_nodes"].items()}
        _judge(r, full, As, G, unc, c)
        count += 1
    dual = sw["common"].get("linearisation_dual")
    if dual and dual["verdict"] in ("certified", "numerical", "certified_infeasible"):
        full = top + ("common", "linearisation_dual")
        c = {"Z": _mats(cert, full + ("Z",), dual["Z"]),
             "W": {tuple(k.split("->")): matrix_at(cert, full + ("W", k)) for k in dual["W"]}}
        emb = {m: matrix_at(cert, top + ("modes", m, "embedding")) for m in modes}
        _judge(dual, full, A, resets, {}, c, emb)
        count += 1
    return count


def _judge(record: dict, path: JsonPath, A, resets, unc, certificate: dict, embeddings=None) -> None:
    """Refuse ``record`` unless its stored certificate passes the check its verdict claims."""
    exact = record["verdict"] != "numerical"
    try:
        ok, message = switched_check(A, resets, unc, certificate, exact, embeddings)
    except (ValueError, KeyError, TypeError) as exc:
        raise CertificateError(f"{json_path(path)}: its matrices do not fit its system ({exc})") from None
    if not ok:
        raise refusal(path, record["verdict"], f"a failed re-check of the stored matrices ({message})")


# ---------------------------------------------------------------------------------- entry


def recheck(cert: dict[str, Any], source: str | Path | None = None) -> int:
    """Recompute every verdict of a validated certificate that its numbers decide (module
    docstring); :class:`VerdictMismatch` at the first that does not follow (prefixed by
    ``source``), :class:`CertificateError` for a matrix of the wrong shape. Returns the number of
    claims checked."""
    try:
        count = recompute(cert)[1]
        count += sum(_recheck_mode(cert, name) for name in cert["modes"]) + _recheck_paper(cert)
        if "switched" in cert:
            count += _recheck_switched(cert)
    except (VerdictMismatch, CertificateError) as exc:
        if source is None:
            raise
        raise type(exc)(f"{source}: {exc}") from None
    return count
