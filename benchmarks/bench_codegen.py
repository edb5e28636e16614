"""Time per call of the generated C (``tau_g``, ``dtau_g_dq``, ``mass_matrix`` of one COMAN mode)
against Pinocchio's ``computeGeneralizedGravity``, ``computeGeneralizedGravityDerivatives`` and
``crba`` on the exported URDF of the same mode, in one run.

Both sides are timed in compiled loops: a C harness around the generated file (``cc -O2``) and a
C++ harness around Pinocchio's library (``c++ -O2``, headers and libraries of the ``pin`` wheel;
Eigen and urdfdom headers from the ``bench`` extra, ``/usr/include`` or ``CPATH``). If the C++
harness cannot be built, Pinocchio's Python API is timed instead and the call overhead is shown.
Before timing, both harnesses print their results at the same seeded q and the script checks that
they agree (tau_g = -g_pin, d tau_g/dq = -dg_pin/dq, M = crba), so equal work is compared.

    python benchmarks/bench_codegen.py [--model coman] [--mode rss] [--calls N] [--repeats R]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import shutil
import subprocess
import sys
import tempfile
import time
import timeit
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hybridwalk.derivation.codegen import generate  # noqa: E402
from hybridwalk.model import load_model  # noqa: E402
from hybridwalk.model.urdf import mode_urdf  # noqa: E402

TARGET_RATIO = 0.1  # target: generated tau_g and dtau_g_dq at or below 0.1x Pinocchio C++
AGREE = 1e-9        # the two harnesses must agree to this (absolute, N m and kg m^2)
FUNCTIONS = ("tau_g", "dtau_g_dq", "mass_matrix")
PINOCCHIO = {"tau_g": "computeGeneralizedGravity", "dtau_g_dq": "computeGeneralizedGravityDerivatives",
             "mass_matrix": "crba"}

# One generated function: query work sizes, call once (values), then time repeats x calls.
_C_HARNESS = r"""
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "@HEADER@"

static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }

typedef int (*eval_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
typedef int (*work_t)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);

static void bench(const char* label, eval_t f, work_t work, int n, int n_out, double* q,
                  long calls, int repeats) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = calloc(sz_arg + 1, sizeof *arg);
  casadi_real** res = calloc(sz_res + 1, sizeof *res);
  casadi_int* iw = calloc(sz_iw + 1, sizeof *iw);
  casadi_real* w = calloc(sz_w + 1, sizeof *w);
  casadi_real* out = calloc(n_out, sizeof *out);
  arg[0] = q; res[0] = out;
  f(arg, res, iw, w, 0);
  printf("value %s", label);
  for (int i = 0; i < n_out; ++i) printf(" %.17g", out[i]);
  printf("\n");
  double q0 = q[0], sink = 0, best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    double t0 = now();
    for (long k = 0; k < calls; ++k) { q[0] = q0 + (k & 1) * 1e-9; f(arg, res, iw, w, 0); sink += out[0]; }
    double dt = (now() - t0) / calls;
    if (dt < best) best = dt;
  }
  q[0] = q0;
  printf("time %s %.3f %g\n", label, best * 1e9, sink);
  free(arg); free(res); free(iw); free(w); free(out);
}

int main(int argc, char** argv) {
  long calls = atol(argv[1]); int repeats = atoi(argv[2]);
  int n = @N@; double q[@N@];
  for (int i = 0; i < n; ++i) q[i] = atof(argv[3 + i]);
@CALLS@
  /* Context: n libm sincos calls at the link angles q_1 + ... + q_m (absolute angles up to each
     link's constant axis), the transcendental work of any exact tau_g of an n-link chain. */
  double angle[@N@], best = 1e300, sink = 0;
  for (int i = 0; i < n; ++i) angle[i] = (i ? angle[i - 1] : 0) + q[i];
  for (int r = 0; r < repeats; ++r) {
    double t0 = now();
    for (long k = 0; k < calls; ++k) {
      for (int i = 0; i < n; ++i) { double s, c; sincos(angle[i] + (k & 1) * 1e-9, &s, &c); sink += s + c; }
    }
    double dt = (now() - t0) / calls;
    if (dt < best) best = dt;
  }
  printf("time sincos_x%d %.3f %g\n", n, best * 1e9, sink);
  return 0;
}
"""

_PIN_LOAD = r"""
#include <pinocchio/parsers/urdf.hpp>
void hw_load(const char* path, pinocchio::Model& model) { pinocchio::urdf::buildModel(std::string(path), model); }
"""

_PIN_HARNESS = r"""
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
using namespace pinocchio;
void hw_load(const char* path, Model& model);

static double now() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

template <class F> static void bench(const char* label, F f, Eigen::VectorXd& qv, long calls, int repeats) {
  const double q0 = qv[0];
  double sink = 0, best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    double t0 = now();
    for (long k = 0; k < calls; ++k) { qv[0] = q0 + (k & 1) * 1e-9; sink += f(); }
    double dt = (now() - t0) / calls;
    if (dt < best) best = dt;
  }
  qv[0] = q0;
  std::printf("time %s %.3f %g\n", label, best * 1e9, sink);
}

static void print(const char* label, const Eigen::MatrixXd& m) {  // column-major, as CasADi
  std::printf("value %s", label);
  for (Eigen::Index j = 0; j < m.cols(); ++j)
    for (Eigen::Index i = 0; i < m.rows(); ++i) std::printf(" %.17g", m(i, j));
  std::printf("\n");
}

int main(int argc, char** argv) {
  Model model;
  hw_load(argv[1], model);
  model.gravity.linear(Eigen::Vector3d(0, 0, -std::atof(argv[2])));
  long calls = std::atol(argv[3]); int repeats = std::atoi(argv[4]);
  Data data(model);
  Eigen::VectorXd qv(model.nq);
  for (int i = 0; i < model.nq; ++i) qv[i] = std::atof(argv[5 + i]);
  const Eigen::Ref<const Eigen::VectorXd> q(qv);  // the type the library is instantiated for
  Eigen::MatrixXd dg = Eigen::MatrixXd::Zero(model.nv, model.nv);
  print("computeGeneralizedGravity", computeGeneralizedGravity(model, data, q));
  computeGeneralizedGravityDerivatives(model, data, q, dg);
  print("computeGeneralizedGravityDerivatives", dg);
  print("crba", crba(model, data, q));  // upper triangle filled
  bench("computeGeneralizedGravity", [&] { return computeGeneralizedGravity(model, data, q)[0]; }, qv, calls, repeats);
  bench("computeGeneralizedGravityDerivatives",
        [&] { computeGeneralizedGravityDerivatives(model, data, q, dg); return dg(0, 0); }, qv, calls, repeats);
  bench("crba", [&] { return crba(model, data, q)(0, 0); }, qv, calls, repeats);
  return 0;
}
"""

# From pinocchioTargets.cmake of pin 4.1.0 (pinocchio_headers, pinocchio_parsers).
_PIN_DEFINES = ["BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
                "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
                "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "NDEBUG"]
_PARSER_DEFINES = ["PINOCCHIO_WITH_URDFDOM", "PINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3",
                   "PINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0", "PINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"]


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def _parse(stdout: str) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    values, times = {}, {}
    for line in stdout.splitlines():
        kind, label, *rest = line.split()
        if kind == "value":
            values[label] = np.array([float(v) for v in rest])
        elif kind == "time":
            times[label] = float(rest[0])
    return values, times


def time_generated(c_file: bytes, h_file: bytes, stem: str, mode: str, q: np.ndarray, calls: int,
                   repeats: int, tmp: Path) -> tuple[dict[str, np.ndarray], dict[str, float], str]:
    """Compile the generated C with a timing harness and run it (values at q, ns per call)."""
    cc = shutil.which("cc")
    if cc is None:
        raise SystemExit("bench_codegen: no C compiler (`cc`) on PATH")
    (tmp / f"{stem}.c").write_bytes(c_file)
    (tmp / f"{stem}.h").write_bytes(h_file)
    n = len(q)
    sizes = {"tau_g": n, "dtau_g_dq": n * n, "mass_matrix": n * n}
    calls_c = "\n".join(f"  bench(\"{mode}_{f}\", {mode}_{f}, {mode}_{f}_work, n, {sizes[f]}, q, calls, repeats);"
                        for f in FUNCTIONS)
    src = _C_HARNESS.replace("@HEADER@", f"{stem}.h").replace("@N@", str(n)).replace("@CALLS@", calls_c)
    (tmp / "harness.c").write_text(src)
    cmd = [cc, "-O2", "-o", str(tmp / "harness_c"), str(tmp / "harness.c"), str(tmp / f"{stem}.c"), "-lm"]
    proc = _run(cmd)
    if proc.returncode:
        raise SystemExit(f"bench_codegen: compiling the generated C failed:\n{proc.stderr}")
    proc = _run([str(tmp / "harness_c"), str(calls), str(repeats), *map(repr, q.tolist())])
    if proc.returncode:
        raise SystemExit(f"bench_codegen: C harness failed:\n{proc.stderr}")
    values, times = _parse(proc.stdout)
    return values, times, " ".join(Path(c).name if i == 0 else c for i, c in enumerate(cmd[:2]))


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "(unknown version)"


def _cmeel_prefix() -> Path | None:
    """The ``cmeel.prefix`` folder of the ``pin`` wheel (headers in include/, libraries in lib/)."""
    spec = importlib.util.find_spec("pinocchio")
    if spec is None or spec.origin is None:
        return None
    for parent in Path(spec.origin).resolve().parents:
        if parent.name == "cmeel.prefix":
            return parent
    return None


def time_pinocchio_cpp(urdf: Path, gravity: float, q: np.ndarray, calls: int, repeats: int,
                       tmp: Path) -> tuple[dict[str, np.ndarray], dict[str, float], str]:
    """Build and run the C++ harness against the ``pin`` wheel's libpinocchio. Raises
    RuntimeError with the reason when it cannot be built."""
    cxx = shutil.which("c++") or shutil.which("g++")
    prefix = _cmeel_prefix()
    if cxx is None:
        raise RuntimeError("no C++ compiler (c++/g++) on PATH")
    if prefix is None:
        raise RuntimeError("Pinocchio is not installed from the `pin` wheel (no cmeel.prefix)")
    includes = [prefix / "include"] + [p for p in (prefix / "include" / "eigen3", prefix / "include" / "urdfdom_headers",
                                                   Path("/usr/include/eigen3")) if p.is_dir()]
    flags = ["-O2", "-std=c++17", *[f"-I{p}" for p in includes], *[f"-D{d}" for d in _PIN_DEFINES]]
    (tmp / "pin_load.cpp").write_text(_PIN_LOAD)
    (tmp / "pin_harness.cpp").write_text(_PIN_HARNESS)
    jobs = [[cxx, *flags, *[f"-D{d}" for d in _PARSER_DEFINES], "-c", str(tmp / "pin_load.cpp"), "-o", str(tmp / "pin_load.o")],
            [cxx, *flags, "-c", str(tmp / "pin_harness.cpp"), "-o", str(tmp / "pin_harness.o")]]
    with ThreadPoolExecutor(2) as pool:  # the two translation units compile in parallel
        for proc in pool.map(_run, jobs):
            if proc.returncode:
                first = next((ln for ln in proc.stderr.splitlines() if "error" in ln), proc.stderr[:300])
                raise RuntimeError(f"the C++ harness does not compile: {first.strip()}")
    lib = prefix / "lib"
    proc = _run([cxx, str(tmp / "pin_load.o"), str(tmp / "pin_harness.o"), "-o", str(tmp / "harness_pin"),
                 f"-L{lib}", "-lpinocchio_parsers", "-lpinocchio_default", f"-Wl,-rpath,{lib}"])
    if proc.returncode:
        raise RuntimeError(f"the C++ harness does not link: {proc.stderr.strip()[:300]}")
    proc = _run([str(tmp / "harness_pin"), str(urdf), repr(gravity), str(calls), str(repeats), *map(repr, q.tolist())])
    if proc.returncode:
        raise RuntimeError(f"the C++ harness failed: {proc.stderr.strip()[:300]}")
    values, times = _parse(proc.stdout)
    return values, times, f"{Path(cxx).name} -O2, libpinocchio {_version('libpinocchio')} of the pin wheel"


def time_pinocchio_python(urdf: Path, gravity: float, q: np.ndarray, calls: int, repeats: int
                          ) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """Pinocchio's Python API (values at q, best-of-repeats ns per call), and two overheads:
    an empty Python call and a trivial Pinocchio binding call."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf))
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    data = model.createData()
    values = {
        "computeGeneralizedGravity": np.array(pin.computeGeneralizedGravity(model, data, q)),
        "computeGeneralizedGravityDerivatives": np.array(pin.computeGeneralizedGravityDerivatives(model, data, q)),
        "crba": np.array(pin.crba(model, data, q)),
    }
    values = {k: v.reshape(-1, order="F") for k, v in values.items()}
    calls_py = {
        "computeGeneralizedGravity": lambda: pin.computeGeneralizedGravity(model, data, q),
        "computeGeneralizedGravityDerivatives": lambda: pin.computeGeneralizedGravityDerivatives(model, data, q),
        "crba": lambda: pin.crba(model, data, q),
        "empty Python call": lambda: None,
        "trivial binding call (read model.nq)": lambda: model.nq,
    }
    n = max(1000, calls // 20)
    times = {k: min(timeit.repeat(f, number=n, repeat=repeats)) / n * 1e9 for k, f in calls_py.items()}
    return values, times


def _check(gen: dict[str, np.ndarray], pin_values: dict[str, np.ndarray], mode: str, n: int, source: str) -> list[str]:
    """Differences beyond AGREE between the generated functions and Pinocchio, as messages."""
    problems = []
    for f in FUNCTIONS:
        ours = gen[f"{mode}_{f}"]
        theirs = pin_values[PINOCCHIO[f]]
        if f == "mass_matrix":  # crba fills the upper triangle only
            up = np.triu(theirs.reshape(n, n, order="F"))
            theirs = (up + np.triu(up, 1).T).reshape(-1, order="F")
        else:
            theirs = -theirs  # Pinocchio's generalized gravity is -tau_g
        err = float(np.abs(ours - theirs).max())
        if not err <= AGREE:
            problems.append(f"{mode}_{f} differs from {source} {PINOCCHIO[f]} by {err:.3g} (> {AGREE:g})")
    return problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default="coman")
    p.add_argument("--mode", default="rss")
    p.add_argument("--calls", type=int, default=1_000_000, help="calls per timed repeat (default 1e6)")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats; the best is reported (default 5)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    model = load_model(args.model)
    mode = model.mode(args.mode)
    rng = np.random.default_rng(args.seed)
    q = rng.uniform(mode.limits[:, 0], mode.limits[:, 1])
    t0 = time.perf_counter()
    artifacts = generate(model)
    stem = f"hybridwalk_{model.name}"
    print(f"bench_codegen: model {model.name}, mode {args.mode} ({mode.n_joints} joints), "
          f"best of {args.repeats} x {args.calls} calls, seed {args.seed} "
          f"(generate: {time.perf_counter() - t0:.2f} s)")

    with tempfile.TemporaryDirectory(prefix="hybridwalk-bench-") as tmpname:
        tmp = Path(tmpname)
        urdf = tmp / f"{model.name}_{args.mode}.urdf"
        urdf.write_text(mode_urdf(model, args.mode))
        t0 = time.perf_counter()
        gen_values, gen_times, gen_how = time_generated(artifacts.files[f"{stem}.c"], artifacts.files[f"{stem}.h"],
                                                        stem, args.mode, q, args.calls, args.repeats, tmp)
        print(f"  generated C harness: {gen_how} ({time.perf_counter() - t0:.1f} s to build and run)")
        t0 = time.perf_counter()
        try:
            cpp_values, cpp_times, cpp_how = time_pinocchio_cpp(urdf, model.gravity, q, args.calls, args.repeats, tmp)
            print(f"  Pinocchio C++ harness: {cpp_how} ({time.perf_counter() - t0:.1f} s to build and run)")
        except RuntimeError as exc:
            cpp_values, cpp_times = None, None
            print(f"  Pinocchio C++ harness unavailable ({exc}); falling back to the Python API")
        py_values, py_times = time_pinocchio_python(urdf, model.gravity, q, args.calls, args.repeats)

    problems = _check(gen_values, py_values, args.mode, mode.n_joints, "Pinocchio (Python)")
    if cpp_values is not None:
        problems += _check(gen_values, cpp_values, args.mode, mode.n_joints, "Pinocchio (C++)")
    if problems:
        for msg in problems:
            print(f"bench_codegen: error: {msg}", file=sys.stderr)
        return 1
    print(f"  results agree with Pinocchio at q (max abs difference <= {AGREE:g}); "
          f"Pinocchio's crba fills the upper triangle, the generated M is full")
    print()

    ref_times, ref_name = (cpp_times, "Pinocchio C++") if cpp_times is not None else (py_times, "Pinocchio Python")
    both = cpp_times is not None
    head = (f"{'function':<12} {'generated C':>12} {ref_name:>16} {'ratio':>7}   "
            f"{'Pinocchio Python' if both else '':>16}  Pinocchio call")
    print(head)
    print("-" * len(head))
    ratios = {}
    for f in FUNCTIONS:
        ours, theirs = gen_times[f"{args.mode}_{f}"], ref_times[PINOCCHIO[f]]
        ratios[f] = ours / theirs
        python = f"{py_times[PINOCCHIO[f]]:>13.1f} ns" if both else f"{'':>16}"
        print(f"{f:<12} {ours:>9.1f} ns {theirs:>13.1f} ns {ratios[f]:>6.3f}x   {python}  {PINOCCHIO[f]}")
    print()
    n = mode.n_joints
    print(f"context: {n} libm sincos calls at the link angles q_1 + ... + q_m take "
          f"{gen_times[f'sincos_x{n}']:.1f} ns: the transcendental work of any exact tau_g of {n} links")
    print(f"context: Python call overhead: empty Python call {py_times['empty Python call']:.1f} ns, "
          f"trivial Pinocchio binding call (read model.nq) {py_times['trivial binding call (read model.nq)']:.1f} ns")
    for f in ("tau_g", "dtau_g_dq"):
        if both:
            verdict = "met" if ratios[f] <= TARGET_RATIO else "NOT met"
            print(f"target {f} <= {TARGET_RATIO:g}x Pinocchio C++: {ratios[f]:.3f}x, {verdict}")
        else:
            print(f"target {f} <= {TARGET_RATIO:g}x Pinocchio C++: not measured (no C++ harness); against the "
                  f"Python API, which includes the call overhead above, {ratios[f]:.3f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
